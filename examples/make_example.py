"""Generate ``examples/light_switch/``: a short synthetic DSO sequence where the light goes out.

A camera pans across a procedural textured wall (rectangles, discs, lines and text drawn
with OpenCV; no external data) and records 40 frames of 376x240 8-bit gray at 20 Hz. From
frame 20 on a light near the top left goes out: ``hdrvo_cli.degrade``'s ``light-off``
degradation in linear space (exposure falls to 5-14 %, with shot and read noise). The folder
is a DSO / TUM-monoVO sequence: ``images/``, ``times.txt`` (with an exposure column, as TUM
monoVO ships), ``camera.txt`` (pinhole, about 70 degrees horizontal field of view).

    python examples/make_example.py [--out examples/light_switch]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from hdrvo_cli.degrade import degrade_frames
from hdrvo_cli.frames import Frame, open_sink
from hdrvo_cli.imageconv import to_float

WIDTH, HEIGHT, FRAMES, RATE, SWITCH = 376, 240, 40, 20.0, 20
STEP = 6  # pan speed, pixels per frame


def wall(seed: int = 2018) -> np.ndarray:
    """The scene: (HEIGHT + 40, WIDTH + STEP * FRAMES + 40) uint8 gray texture."""
    rng = np.random.default_rng(seed)
    h, w = HEIGHT + 40, WIDTH + STEP * FRAMES + 40
    image = np.full((h, w), 120, np.uint8)
    for _ in range(90):
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        shade = int(rng.integers(30, 230))
        if rng.random() < 0.5:
            size = rng.integers(8, 60, 2)
            cv2.rectangle(image, (x, y), (x + int(size[0]), y + int(size[1])), shade, -1)
        else:
            cv2.circle(image, (x, y), int(rng.integers(5, 30)), shade, -1, cv2.LINE_AA)
    for _ in range(25):
        p, q = rng.integers(0, (w, h), 2), rng.integers(0, (w, h), 2)
        cv2.line(image, tuple(map(int, p)), tuple(map(int, q)), int(rng.integers(0, 255)), 2)
    for i in range(8):
        origin = (int(rng.integers(0, w - 120)), int(rng.integers(20, h)))
        cv2.putText(image, f"HDR-VO {i}", origin, cv2.FONT_HERSHEY_SIMPLEX, 0.8, 240, 2)
    return cv2.GaussianBlur(image, (3, 3), 0.8)


def frames(scene: np.ndarray):
    """The pan: frame i is the window at x = 20 + STEP * i, with a small vertical sway."""
    for i in range(FRAMES):
        x, y = 20 + STEP * i, 20 + int(round(8 * np.sin(i / 6.0)))
        crop = scene[y : y + HEIGHT, x : x + WIDTH]
        yield Frame(to_float(crop), f"{i:05d}.png", i, i / RATE, 8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "light_switch")
    args = parser.parse_args()
    images = args.out / "images"
    degraded = degrade_frames(
        frames(wall()), "light-off", count=FRAMES, switch_frame=SWITCH, fraction=0.95, ambient=0.9
    )
    with open_sink(images, overwrite=True) as sink:
        for frame in degraded:
            sink.write(frame)
    times = "".join(f"{i:05d} {i / RATE:.6f} 10.000\n" for i in range(FRAMES))
    (args.out / "times.txt").write_text(times)
    fx = 0.5 * WIDTH / np.tan(np.radians(35.0))
    (args.out / "camera.txt").write_text(
        f"{fx:.3f} {fx:.3f} {WIDTH / 2:.1f} {HEIGHT / 2:.1f} 0\n{WIDTH} {HEIGHT}\nnone\n"
        f"{WIDTH} {HEIGHT}\n"
    )
    print(f"wrote {FRAMES} frames to {images}")


if __name__ == "__main__":
    main()
