"""A stand-in for DSO / ORB-SLAM in tests: writes a TUM trajectory from ground truth.

Reads the frame times from a DSO ``times.txt`` and the ground truth (TUM), interpolates the
ground-truth positions at the frame times, maps them into an arbitrary frame and scale
(monocular VO has neither) and adds Gaussian noise. Behaviour per method, so one
``hdrvo evaluate`` run exercises every outcome:

    python fake_vo.py --times T --gt GT --out TRAJ --method M
        [--fail M1,M2] [--hang M3] [--partial M4] [--noise 0.005] [--scale 0.3]
    python fake_vo.py --gt GT files=IMAGES calib=CAMERA [mode=1 ...] [kfonly=0|1]

``--fail``: exit with status 3 and a message on stderr; ``--hang``: sleep for an hour (for
timeout tests); ``--partial``: track only the first half of the frames. The second form acts
like DSO's ``dso_dataset``: times from ``times.txt`` next to IMAGES, ``result.txt`` written in
the working directory, every frame with ``kfonly=0`` and every 5th (keyframes) otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time
import zlib
from pathlib import Path

import numpy as np


def _load(path: str, columns: int) -> np.ndarray:
    rows = [
        [float(v) for v in line.split()[:columns]]
        for line in open(path)
        if line.strip() and not line.startswith("#")
    ]
    return np.array(rows, np.float64)


def main() -> int:
    dso = dict(a.split("=", 1) for a in sys.argv[1:] if "=" in a and not a.startswith("-"))
    parser = argparse.ArgumentParser()
    parser.add_argument("--times", default=str(Path(dso.get("files", ".")).parent / "times.txt"))
    parser.add_argument("--gt", required=True)
    parser.add_argument("--out", default="result.txt")
    parser.add_argument("--method", default="")
    parser.add_argument("--fail", default="")
    parser.add_argument("--hang", default="")
    parser.add_argument("--partial", default="")
    parser.add_argument("--noise", type=float, default=0.005)
    parser.add_argument("--scale", type=float, default=0.3)
    args = parser.parse_args([a for a in sys.argv[1:] if a.split("=", 1)[0] not in dso])
    if dso and not Path(dso["calib"]).is_file():
        print(f"fake DSO: no calibration {dso['calib']}", file=sys.stderr)
        return 1
    print(f"fake VO for method {args.method!r}")

    def listed(names: str) -> bool:
        return args.method in {n for n in names.split(",") if n}

    if listed(args.fail):
        print("fake VO: tracking lost during initialization", file=sys.stderr)
        return 3
    if listed(args.hang):
        time.sleep(3600)
    times = _load(args.times, 2)[:, 1]
    gt = _load(args.gt, 8)
    if listed(args.partial):
        times = times[: len(times) // 2]
    if dso and dso.get("kfonly", "1") != "0":
        times = times[::5]
    positions = np.stack([np.interp(times, gt[:, 0], gt[:, k]) for k in (1, 2, 3)], axis=1)
    rng = np.random.default_rng(zlib.crc32(args.method.encode()))
    angle = 0.7
    rot = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    estimate = args.scale * positions @ rot.T + [0.5, -1.0, 2.0]
    estimate += rng.normal(0.0, args.noise, estimate.shape)
    with open(args.out, "w") as out:
        for t, p in zip(times, estimate, strict=True):
            out.write(f"{t:.9f} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} 0 0 0 1\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
