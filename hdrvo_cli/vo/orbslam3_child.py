"""One ORB-SLAM3 monocular trial in its own process (``hdrvo evaluate --vo orbslam3``).

    python -m hdrvo_cli.vo.orbslam3_child VOCABULARY SETTINGS IMAGES TIMES TRAJ STATES
        [--speed S]

Feeds the 8-bit gray PNGs in IMAGES (file-name order) with the times in TIMES (DSO
``times.txt``: ``index seconds`` per line) to ``orbslam3.System`` (the ``orbslam3-python``
wheel) at S times real time (default 0.5; 0: as fast as possible). ORB-SLAM3 maps in a
background thread and refuses keyframes while mapping is busy, so frames fed faster than
mapping absorbs them lose track; pacing makes the result independent of the CPU's speed as
long as tracking one frame takes less than the paced frame interval.

Writes TRAJ (TUM, camera-to-world, seconds: the pose of every frame whose tracking state is
``OK``) and STATES (``seconds state milliseconds`` per frame: the tracking state after the
frame and the time ``process_image_mono`` took). hdrvo runs this as a child so that an abort,
segfault or hang inside ORB-SLAM3 ends only this trial (recorded as failed), never hdrvo.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from ..frames.atomic import atomic_write
from ..synth.trajectory import rotation_to_quaternion
from .trajectory import Trajectory, write_tum


def read_times(path: Path) -> np.ndarray:
    """Seconds from a DSO ``times.txt`` (``index seconds [exposure]`` per line), (N,) float64."""
    rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
    return np.array([float(row[1]) for row in rows], np.float64)


def paced(times: np.ndarray, speed: float) -> Iterator[int]:
    """Frame indices, each yielded no earlier than ``(times[i] - times[0]) / speed`` seconds
    after the first (``speed`` 0: at once). A late frame is not dropped, only not waited for."""
    start = time.monotonic()
    for i, stamp in enumerate(times):
        if speed > 0:
            delay = start + (stamp - times[0]) / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        yield i


def camera_to_world(world_to_camera: np.ndarray) -> np.ndarray:
    """Invert a 4x4 rigid world-to-camera pose (ORB-SLAM's ``Tcw``) into camera-to-world."""
    rotation, translation = world_to_camera[:3, :3], world_to_camera[:3, 3]
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation.T, -rotation.T @ translation
    return pose


def run(
    vocabulary: str, settings: str, images: Sequence[Path], times: np.ndarray, speed: float
) -> tuple[Trajectory, list[tuple[float, str, float]]]:
    """Track ``images`` (paths) stamped ``times`` (s); the OK poses and per-frame states."""
    import orbslam3

    system = orbslam3.System(vocabulary, settings, orbslam3.Sensor.MONOCULAR)
    system.set_use_viewer(False)
    if not system.initialize():
        raise RuntimeError("ORB-SLAM3 did not initialise (vocabulary or settings unreadable?)")
    ok = orbslam3.TrackingState.OK
    stamps, positions, quats, states = [], [], [], []
    for i in paced(times, speed):
        image = cv2.imread(str(images[i]), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise RuntimeError(f"cannot read {images[i]}")
        started = time.monotonic()
        system.process_image_mono(image, float(times[i]))
        state = system.get_tracking_state()
        states.append((float(times[i]), state.name, 1000.0 * (time.monotonic() - started)))
        if state == ok:
            pose = camera_to_world(np.asarray(system.get_frame_pose(), np.float64))
            stamps.append(times[i])
            positions.append(pose[:3, 3])
            quats.append(rotation_to_quaternion(pose[:3, :3]))
    system.shutdown()
    trajectory = Trajectory(
        np.asarray(stamps, np.float64),
        np.asarray(positions, np.float64).reshape(-1, 3),
        np.asarray(quats, np.float64).reshape(-1, 4),
    )
    return trajectory, states


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry (see the module docstring); exit status 0, or 1 with a message."""
    parser = argparse.ArgumentParser(prog="python -m hdrvo_cli.vo.orbslam3_child")
    for name in ("vocabulary", "settings", "images", "times", "traj", "states"):
        parser.add_argument(name)
    parser.add_argument("--speed", type=float, default=0.5)
    args = parser.parse_args(argv)
    images = sorted(Path(args.images).glob("*.png"))
    times = read_times(Path(args.times))
    if len(images) != len(times):
        print(f"{len(images)} images but {len(times)} times in {args.times}", file=sys.stderr)
        return 1
    try:
        trajectory, states = run(args.vocabulary, args.settings, images, times, args.speed)
    except RuntimeError as exc:
        print(f"orbslam3_child: {exc}", file=sys.stderr)
        return 1
    write_tum(args.traj, trajectory)
    lines = "".join(f"{t:.9f} {state} {ms:.1f}\n" for t, state, ms in states)
    atomic_write(Path(args.states), ("# seconds state track_ms\n" + lines).encode())
    print(f"orbslam3_child: {len(trajectory)} of {len(states)} frames tracked (state OK)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
