"""Runs an external VO program (DSO, ORB-SLAM, ...) on a prepared sequence and reads its
trajectory.

The command is a template; each ``{name}`` is replaced by a path (see :data:`PLACEHOLDERS`).
It is split like a shell line (``shlex``) but not run by a shell. The VO runs with its output
folder as the working directory (DSO and ORB-SLAM write their trajectories there), so
template words that are existing relative paths (also after ``key=``) are made absolute
first. stdout and stderr go to ``stdout.txt`` / ``stderr.txt`` in it and ``run.json``
records the outcome (with the command line and the caller's ``info``, e.g. pacing).
A run that exits non-zero, times out (the whole process group is killed) or leaves no
readable TUM trajectory is recorded as failed, not raised.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shlex
import signal
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import HdrvoError
from ..frames.atomic import atomic_write
from ..imageconv import to_gray, to_uint
from .calib import Intrinsics
from .trajectory import Trajectory, read_tum

PLACEHOLDERS = {
    "images": "folder holding only the frames, named by 19-digit nanosecond stamp",
    "calib": "DSO camera.txt for the frames",
    "settings": "ORB-SLAM2/3 monocular settings.yaml (camera block + stock ORB settings)",
    "times": "DSO times.txt (id, seconds) next to the images folder",
    "times_ns": "EuRoC-style list of nanosecond stamps (ORB-SLAM mono_euroc)",
    "seq": "the input folder: images/, rgb.txt (ORB-SLAM mono_tum), mav0/cam0/data -> images "
    "(ORB-SLAM3 mono_euroc), times.txt, ...",
    "out": "this run's output folder (also the working directory)",
    "traj": "where the VO should write its TUM trajectory (out/trajectory.txt)",
    "method": "the enhancement method's name",
}
# read in this order when {traj} was not written
TRAJECTORY_NAMES = ("result.txt", "CameraTrajectory.txt", "KeyFrameTrajectory.txt")
_FIELD = re.compile(r"\{(\w*)\}")


def check_template(template: str) -> None:
    """Raise :class:`HdrvoError` for an empty template or an unknown placeholder."""
    try:
        tokens = shlex.split(template)
    except ValueError as exc:
        raise HdrvoError(f"cannot parse --vo-cmd: {exc}") from exc
    if not tokens:
        raise HdrvoError("--vo-cmd is empty")
    unknown = sorted({m for m in _FIELD.findall(template)} - set(PLACEHOLDERS))
    if unknown:
        raise HdrvoError(
            f"unknown placeholder {{{unknown[0]}}} in --vo-cmd; use {', '.join(PLACEHOLDERS)}"
        )


@dataclasses.dataclass(frozen=True)
class VoInput:
    """A sequence prepared for VO: ``root`` holds ``images/`` and the files below."""

    root: Path
    times: np.ndarray

    @property
    def paths(self) -> dict[str, Path]:
        """Placeholder name -> path for the input side."""
        return {
            "images": self.root / "images",
            "calib": self.root / "camera.txt",
            "settings": self.root / "settings.yaml",
            "times": self.root / "times.txt",
            "times_ns": self.root / "times_ns.txt",
            "seq": self.root,
        }


def write_vo_input(
    frames: Iterable[tuple[np.ndarray, float]], dst: str | Path, intrinsics: Intrinsics
) -> VoInput:
    """Write ``(image, timestamp_s)`` pairs as a VO input folder ``dst`` and return it.

    Images (H, W) or (H, W, 3) float32 [0, 1] are written as 8-bit gray PNG named
    ``<19-digit ns stamp>.png`` (name order = time order, as DSO and mono_euroc need), with
    ``times.txt`` (DSO), ``times_ns.txt`` (mono_euroc), ``rgb.txt`` (TUM, mono_tum),
    ``camera.txt`` (DSO), ``settings.yaml`` (ORB-SLAM) and a link ``mav0/cam0/data`` ->
    ``images`` (ORB-SLAM3's mono_euroc appends that path). An earlier ``images/`` is cleared.
    """
    root = Path(dst)
    images = root / "images"
    images.mkdir(parents=True, exist_ok=True)
    for old in images.iterdir():
        old.unlink()
    stamps: list[str] = []
    times: list[float] = []
    for image, stamp in frames:
        ns = f"{round(stamp * 1e9):019d}"
        ok, data = cv2.imencode(".png", to_uint(to_gray(image), 8))
        if not ok:
            raise HdrvoError(f"cannot encode frame for {images / ns}.png")
        atomic_write(images / f"{ns}.png", data.tobytes())
        stamps.append(ns)
        times.append(stamp)
    if len(times) > 1 and np.any(np.diff(times) <= 0):
        raise HdrvoError(f"frame timestamps for {root} are not strictly increasing")
    rows = list(zip(stamps, times, strict=True))
    atomic_write(
        root / "times.txt", "".join(f"{i} {t:.9f}\n" for i, t in enumerate(times)).encode()
    )
    atomic_write(root / "times_ns.txt", "".join(f"{s}\n" for s in stamps).encode())
    rgb = "# color images\n# file: hdrvo\n# timestamp filename\n"
    rgb += "".join(f"{t:.9f} images/{s}.png\n" for s, t in rows)
    atomic_write(root / "rgb.txt", rgb.encode())
    atomic_write(root / "camera.txt", intrinsics.dso_camera_txt().encode())
    step = float(np.median(np.diff(times))) if len(times) > 1 else 0.05
    atomic_write(root / "settings.yaml", intrinsics.orbslam_yaml(1.0 / step).encode())
    link = root / "mav0" / "cam0" / "data"
    link.parent.mkdir(parents=True, exist_ok=True)
    if not link.is_symlink():
        link.symlink_to(Path("..") / ".." / "images", target_is_directory=True)
    return VoInput(root, np.asarray(times))


@dataclasses.dataclass
class VoRun:
    """One VO run: ``status`` is ``ok``, ``failed``, ``timeout`` or ``no trajectory`` (and
    ``no overlap`` once scoring finds no poses at ground-truth times)."""

    method: str
    trial: int
    out: Path
    status: str
    message: str = ""
    returncode: int | None = None
    seconds: float = 0.0
    trajectory: Trajectory | None = dataclasses.field(default=None, repr=False)

    def record(self) -> dict:
        """JSON-ready summary (no trajectory)."""
        return {
            "method": self.method,
            "trial": self.trial,
            "status": self.status,
            "message": self.message,
            "returncode": self.returncode,
            "seconds": round(self.seconds, 3),
            "poses": 0 if self.trajectory is None else len(self.trajectory),
            "out": str(self.out),
        }


def _absolute(token: str) -> str:
    """``token`` (or the value of ``key=token``) made absolute if it is an existing relative
    path from the current directory, since the VO runs in its output folder."""
    key, sep, value = token.rpartition("=") if "=" in token else ("", "", token)
    if value and not os.path.isabs(value) and os.path.exists(value):
        value = os.path.abspath(value)
    return f"{key}{sep}{value}"


def _command(template: str, values: dict[str, Path | str]) -> list[str]:
    tokens = [_absolute(token) for token in shlex.split(template)]
    return [_FIELD.sub(lambda m: str(values[m.group(1)]), token) for token in tokens]


def _read_result(run: VoRun, traj: Path, frame_times: np.ndarray) -> None:
    candidates = [traj] + [run.out / name for name in TRAJECTORY_NAMES]
    found = next((p for p in candidates if p.is_file()), None)
    if found is None:
        run.status, run.message = (
            "no trajectory",
            f"no {traj.name} or {', '.join(TRAJECTORY_NAMES)}",
        )
        return
    try:
        trajectory = read_tum(found)
    except HdrvoError as exc:
        run.status, run.message = "no trajectory", str(exc)
        return
    if len(trajectory) == 0:
        run.status, run.message = "no trajectory", f"{found.name} is empty"
        return
    run.message = found.name
    if _in_nanoseconds(trajectory.times, frame_times):
        trajectory.times = trajectory.times * 1e-9
        run.message += " (nanosecond stamps)"
    run.trajectory = trajectory


def _in_nanoseconds(times: np.ndarray, frame_times: np.ndarray) -> bool:
    """True when ``times`` are the frame times in nanoseconds (ORB-SLAM3's EuRoC output)."""
    reference = float(np.median(np.abs(frame_times))) if len(frame_times) else 0.0
    value = float(np.median(np.abs(times)))
    return reference > 0 and 1e8 < value / reference < 1e10


def run_vo(
    template: str,
    vo_input: VoInput,
    out: str | Path,
    *,
    method: str,
    trial: int = 0,
    timeout: float = 600.0,
    env: Mapping[str, str] | None = None,
    info: Mapping[str, Any] | None = None,
) -> VoRun:
    """Run the VO command once on ``vo_input`` with output folder ``out`` (see module doc).

    ``env``: variables set for the command on top of this process's environment; ``info``:
    JSON-ready facts stored under ``"vo"`` in ``run.json``.
    """
    out = Path(out).absolute()  # the VO runs in ``out``: every path it gets is absolute
    out.mkdir(parents=True, exist_ok=True)
    traj = out / "trajectory.txt"
    for stale in [traj, *(out / n for n in TRAJECTORY_NAMES)]:
        stale.unlink(missing_ok=True)
    inputs = {name: path.absolute() for name, path in vo_input.paths.items()}
    values: dict[str, Path | str] = {**inputs, "out": out, "traj": traj, "method": method}
    args = _command(template, values)
    run = VoRun(method, trial, out, "ok")
    started = time.monotonic()
    with open(out / "stdout.txt", "wb") as stdout, open(out / "stderr.txt", "wb") as stderr:
        try:
            process = subprocess.Popen(
                args,
                cwd=out,
                stdout=stdout,
                stderr=stderr,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                env=None if env is None else {**os.environ, **env},
            )
        except OSError as exc:
            run.status, run.message = "failed", f"cannot start {args[0]}: {exc.strerror or exc}"
        else:
            try:
                run.returncode = process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
                run.status, run.message = "timeout", f"killed after {timeout:g} s"
    run.seconds = time.monotonic() - started
    if run.status == "ok" and run.returncode != 0:
        run.status, run.message = "failed", f"exit status {run.returncode}"
    if run.status == "ok":
        _read_result(run, traj, vo_input.times)
    record = {**run.record(), "command": args, "vo": dict(info or {})}
    atomic_write(out / "run.json", (json.dumps(record, indent=2) + "\n").encode())
    return run


@dataclasses.dataclass(frozen=True)
class VoJob:
    """One queued run of :func:`run_vo`."""

    template: str
    vo_input: VoInput
    out: Path
    method: str
    trial: int
    env: Mapping[str, str] | None = None
    info: Mapping[str, Any] | None = None


def run_jobs(
    jobs: Sequence[VoJob],
    *,
    workers: int = 1,
    timeout: float = 600.0,
    on_done: Callable[[VoRun], None] | None = None,
) -> list[VoRun]:
    """Run ``jobs`` with ``workers`` in parallel; results in the order of ``jobs``."""

    def one(job: VoJob) -> VoRun:
        run = run_vo(
            job.template,
            job.vo_input,
            job.out,
            method=job.method,
            trial=job.trial,
            timeout=timeout,
            env=job.env,
            info=job.info,
        )
        if on_done is not None:
            on_done(run)
        return run

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        return list(pool.map(one, jobs))
