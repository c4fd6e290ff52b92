"""tone-net exported to ONNX (``hdrvo export``) in onnxruntime against hdrvo's own enhancer.

Exports the shipped tone-net at ``--profile`` to a temporary file, then times one streaming
step per frame, both on one thread (onnxruntime ``intra_op_num_threads=1``, OpenCV
``setNumThreads(1)``): the exported graph (frame and state in, frame and state out) and
``ToneEnhancer.__call__``, in turns, over the 95 EuRoC frames (752x480) in ../shared/data and
the same resized to 160x120 (INTER_AREA). Prints per size the median and the range over
``--repeats`` passes of milliseconds per frame, and the largest difference between the two
outputs; asserts nothing.

    python benchmarks/bench_tone_onnx.py --profile direct --repeats 5
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import onnxruntime

from hdrvo_cli.export import export_model
from hdrvo_cli.tone.enhancer import PROFILES, tone_enhancer
from hdrvo_cli.tone.stream_onnx import STATE_SHAPE

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared/data/euroc_v1_01_micro"


def frames(data: Path, size: tuple[int, int] | None) -> list[np.ndarray]:
    """The EuRoC frames as float32 [0, 1], resized to ``size`` (w, h) where given."""
    out = []
    for path in sorted((data / "cam0" / "data").glob("*.png")):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if size is not None:
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        out.append(image.astype(np.float32) / 255.0)
    return out


class GraphStream:
    """The exported graph as a stream: ``__call__(image)`` runs one step and keeps its output;
    :meth:`reset` zeros the state and forgets the outputs."""

    def __init__(self, session: onnxruntime.InferenceSession) -> None:
        self.session, self.outputs = session, []
        self.state = np.zeros(STATE_SHAPE, np.float32)

    def reset(self) -> None:
        self.state[:] = 0.0
        self.outputs.clear()

    def __call__(self, image: np.ndarray) -> None:
        enhanced, self.state = self.session.run(None, {"image": image[None, None],
                                                       "state": self.state})
        self.outputs.append(enhanced[0, 0])


def per_frame_ms(step, images: list[np.ndarray]) -> float:
    start = time.perf_counter()
    for image in images:
        step(image)
    return (time.perf_counter() - start) * 1000.0 / len(images)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--profile", choices=sorted(PROFILES), default="direct")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args()
    name = "tone-net" if args.profile == "balanced" else f"tone-net-{args.profile}"
    cv2.setNumThreads(1)
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / f"{name}.onnx"
        export_model(name, path, check=False)
        session = onnxruntime.InferenceSession(str(path), options,
                                               providers=["CPUExecutionProvider"])
    enhancer = tone_enhancer(name)
    print(f"{name}, one thread each, {platform.node()} ({platform.machine()}), onnxruntime "
          f"{onnxruntime.__version__}, OpenCV {cv2.__version__}, {args.repeats} passes:\n")
    print("| frames | exported graph (onnxruntime) ms/frame | hdrvo's enhancer ms/frame | "
          "max abs difference |")
    print("|---|---|---|---|")
    for size in (None, (160, 120)):
        images = frames(args.data, size)
        graph = GraphStream(session)
        times: dict[str, list[float]] = {"graph": [], "enhancer": []}
        for _ in range(args.repeats):
            graph.reset()
            times["graph"].append(per_frame_ms(graph, images))
            enhancer.reset()
            times["enhancer"].append(per_frame_ms(enhancer, images))
        enhancer.reset()
        diff = max(float(np.abs(out - enhancer(image)).max())
                   for out, image in zip(graph.outputs, images, strict=True))
        cells = [f"{statistics.median(v):.2f} ({min(v):.2f}-{max(v):.2f})"
                 for v in times.values()]
        height, width = images[0].shape
        print(f"| {len(images)} x {width}x{height} | {cells[0]} | {cells[1]} | {diff:.1e} |")


if __name__ == "__main__":
    main()
