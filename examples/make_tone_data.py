"""Build the folder of well-exposed images that the shipped tone-net was trained on.

    python examples/make_tone_data.py /work/data/tone_clean [ROOMS]
    hdrvo train /work/data/tone_clean -m tone-net -o /work/runs/tone3 --threads 2

35 gray images: every 8th EuRoC V1_01 cam0 frame (12), the four Memorial Church exposures
whose mean brightness is 0.2-0.6, 7 lit frames of examples/light_switch, and 12 of
scikit-image's training photos (the synthetic drawings horse, logo, shepp_logan_phantom and
colorwheel left out). No frame of rpg_slider_depth or of any synthetic test sequence — the
VO benchmark's rows — is among them. Images are linked or written as PNG; nothing in
../shared/data is modified.

With ROOMS, a folder of ``hdrvo synth sets --clean`` (rooms from the training pool, which no
test sequence draws from), one frame per room is linked too: the first pose's setup with the
least clipping among those with mean brightness 0.2-0.6 and under 3 % clipped: the data the
`rooms` ensemble of docs/vo-benchmark.md was fine-tuned on (not shipped).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
PHOTOS = ("astronaut", "camera", "cell", "coins", "grass", "gravel", "hubble_deep_field",
          "immunohistochemistry", "moon", "page", "retina", "rocket")


def link(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.exists():
        dst.symlink_to(src.resolve())


def room_frame(room: Path) -> Path | None:
    """The first pose's best-exposed setup of a rendered room (see the module docstring)."""
    best = None
    for path in sorted(room.glob("illum_*/frame_000000.png")):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) / 255
        clipped = float((image >= 254 / 255).mean())
        if 0.2 < image.mean() < 0.6 and clipped < 0.03 and (best is None or clipped < best[0]):
            best = (clipped, path)
    return None if best is None else best[1]


def main(out: Path, rooms: Path | None = None) -> None:
    import skimage.data

    for path in sorted((SHARED / "euroc_v1_01_micro" / "cam0" / "data").glob("*.png"))[::8]:
        link(path, out / "euroc" / path.name)
    for path in sorted((SHARED / "memorial_exposures").glob("*.png")):
        if 0.2 < cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).mean() / 255 < 0.6:
            link(path, out / "memorial" / path.name)
    for index in range(0, 20, 3):
        path = REPO / "examples" / "light_switch" / "images" / f"{index:05d}.png"
        link(path, out / "light_switch" / path.name)
    (out / "photos").mkdir(parents=True, exist_ok=True)
    for name in PHOTOS:
        image = np.asarray(getattr(skimage.data, name)())
        if image.ndim == 3:
            image = cv2.cvtColor(image[..., :3], cv2.COLOR_RGB2GRAY)
        cv2.imwrite(str(out / "photos" / f"{name}.png"), image)
    for room in sorted(rooms.glob("*/synth.json")) if rooms else []:
        frame = room_frame(room.parent)
        if frame is not None:
            link(frame, out / "rooms" / f"{room.parent.name}.png")
    print(f"{sum(1 for _ in out.rglob('*.png'))} images in {out}")


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: python examples/make_tone_data.py OUT [ROOMS]")
    main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) == 3 else None)
