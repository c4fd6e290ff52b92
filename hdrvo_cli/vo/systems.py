"""The VO systems ``hdrvo evaluate`` runs, as command templates for :mod:`hdrvo_cli.vo.runner`.

* ``orbslam3``: ORB-SLAM3 monocular from the ``orbslam3-python`` wheel, one child process
  per trial (:mod:`hdrvo_cli.vo.orbslam3_child`), frames fed at ``speed`` times real time.
  Non-deterministic (mapping runs in a thread), so 3 trials by default.
* ``dso``: DSO's ``dso_dataset`` with ``mode=1 preset=0`` (no photometric calibration,
  default settings, every frame processed whatever the CPU speed) and ``kfonly=0`` when the
  binary knows that argument (the VO kit's patched build), so every tracked frame has a pose.
  An upstream binary writes keyframe poses only. The argument is detected from the binary's
  bytes: DSO parses arguments with ``sscanf(arg, "kfonly=%d", ...)``, so a binary that
  accepts it contains the string ``kfonly=`` (running it instead would need a sequence).
* any other program: a ``--vo-cmd`` template.
"""

from __future__ import annotations

import dataclasses
import mmap
import os
import shlex
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import HdrvoError
from .runner import VoInput, VoJob, check_template

SYSTEMS = ("orbslam3", "dso")
ORBSLAM3_INSTALL = "pip install --no-deps orbslam3-python==2.0.0"
ORBSLAM3_TRIALS = 3
DSO_ENV = "HDRVO_DSO_BIN"
# the folder holding the hdrvo_cli package
_PACKAGE_ROOT = Path(__file__).resolve().parents[2]


@dataclasses.dataclass(frozen=True)
class VoSystem:
    """How to run one VO: a runner template, the environment it needs on top of ours, its
    default number of trials, whether it writes a pose for ``every_frame`` it tracks (then a
    frame without one is lost; else frames between poses count as tracked, as for keyframe
    trajectories), JSON-ready ``info`` (recorded in results.json and every run.json) and a
    one-line ``note`` for the printed tables."""

    name: str
    template: str
    trials: int = 1
    every_frame: bool = False
    env: Mapping[str, str] = dataclasses.field(default_factory=dict)
    info: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    note: str = ""

    def jobs(
        self, vo_input: VoInput, root: Path, method: str, trials: int, first: int = 0
    ) -> list[VoJob]:
        """``trials`` runs on ``vo_input``, in ``root/trial_<first>`` ...
        ``root/trial_<first + trials - 1>``."""
        return [
            VoJob(self.template, vo_input, root / f"trial_{k}", method, k, self.env, self.info)
            for k in range(first, first + trials)
        ]

    def record(self) -> dict[str, Any]:
        """JSON-ready description (results.json)."""
        return {
            "name": self.name,
            "template": self.template,
            "every_frame": self.every_frame,
            "note": self.note,
            **self.info,
        }


def _child_env() -> dict[str, str]:
    """For a source checkout, PYTHONPATH with the checkout first, so that the child (which
    runs in the trial folder) imports this hdrvo_cli; nothing for an installed package."""
    if not (_PACKAGE_ROOT / "pyproject.toml").is_file():
        return {}
    paths = [str(_PACKAGE_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {"PYTHONPATH": os.pathsep.join(paths)}


def check_orbslam3(env: Mapping[str, str]) -> None:
    """Raise :class:`HdrvoError` with the install command unless a child Python (``env`` on
    top of ours) can ``import orbslam3``: the import is tried in a subprocess, as the
    trials will run it, so a broken wheel is caught too and this process stays clean."""
    try:
        result = subprocess.run(
            [sys.executable, "-c", "import orbslam3"],
            env={**os.environ, **env},
            capture_output=True,
            text=True,
            timeout=120,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise HdrvoError(f"cannot check the orbslam3 module: {exc}") from exc
    if result.returncode != 0:
        lines = result.stderr.strip().splitlines() or [f"exit status {result.returncode}"]
        raise HdrvoError(
            f"--vo orbslam3 needs the ORB-SLAM3 wheel ({lines[-1]}); install it with: "
            f"{ORBSLAM3_INSTALL}"
        )


def orbslam3_system(vocabulary: str | Path | None, speed: float = 0.5) -> VoSystem:
    """ORB-SLAM3 monocular with ``vocabulary`` (DBoW2 text file), frames fed at ``speed``
    (>= 0) times real time, 0 meaning as fast as possible. Raises :class:`HdrvoError` when
    the vocabulary is missing or the ``orbslam3`` module cannot be imported."""
    if vocabulary is None:
        raise HdrvoError("--vo orbslam3 needs --orb-vocabulary FILE (e.g. ORBvoc.txt)")
    path = Path(vocabulary)
    if not path.is_file():
        raise HdrvoError(f"ORB vocabulary not found: {path}")
    if not speed >= 0:
        raise HdrvoError(f"--orb-speed must be >= 0 (0: as fast as possible), got {speed}")
    env = _child_env()
    check_orbslam3(env)
    prefix = shlex.join([sys.executable, "-m", "hdrvo_cli.vo.orbslam3_child", str(path.resolve())])
    template = f"{prefix} {{settings}} {{images}} {{times}} {{traj}} {{out}}/states.txt"
    template += f" --speed {float(speed)!r}"
    pacing = "as fast as possible" if speed == 0 else f"{speed:g}x real time"
    info = {"system": "orbslam3", "vocabulary": str(path.resolve()), "speed": speed}
    note = f"VO: ORB-SLAM3 monocular, frames fed {pacing}, vocabulary {path.name}"
    return VoSystem("orbslam3", template, ORBSLAM3_TRIALS, True, env, info, note)


def dso_accepts_kfonly(binary: Path) -> bool:
    """True when the ``dso_dataset`` binary parses ``kfonly=`` (see the module docstring)."""
    if binary.stat().st_size == 0:
        return False
    with open(binary, "rb") as file, mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as data:
        return data.find(b"kfonly=") >= 0


def dso_system(binary: str | Path | None) -> VoSystem:
    """DSO's ``dso_dataset`` at ``binary`` (None: ``$HDRVO_DSO_BIN``) with the preset above."""
    binary = binary or os.environ.get(DSO_ENV)
    if not binary:
        raise HdrvoError(f"--vo dso needs --dso-bin PATH (or {DSO_ENV}) to dso_dataset")
    path = Path(binary)
    if not path.is_file() or not os.access(path, os.X_OK):
        raise HdrvoError(f"DSO binary not found or not executable: {path}")
    all_frames = dso_accepts_kfonly(path)
    template = shlex.quote(str(path.resolve()))
    template += " files={images} calib={calib} mode=1 preset=0 nogui=1 quiet=1 nolog=1"
    template += " kfonly=0" if all_frames else ""
    poses = "all frames" if all_frames else "keyframes"
    info = {"system": "dso", "binary": str(path.resolve()), "poses": poses}
    note = (
        "VO: DSO mode=1 preset=0, poses of all tracked frames (kfonly=0)"
        if all_frames
        else "VO: DSO mode=1 preset=0, keyframe poses only (this binary has no kfonly option; "
        "frames between keyframes count as tracked)"
    )
    return VoSystem("dso", template, 1, all_frames, {}, info, note)


def vo_system(
    vo: str | None = None,
    *,
    vo_cmd: str | None = None,
    dso_bin: str | Path | None = None,
    orb_vocabulary: str | Path | None = None,
    orb_speed: float = 0.5,
) -> VoSystem | None:
    """The system ``--vo NAME`` (one of :data:`SYSTEMS`) or ``--vo-cmd TEMPLATE`` asks for;
    None when neither is given. Raises :class:`HdrvoError` for both or a bad choice."""
    if vo is not None and vo_cmd is not None:
        raise HdrvoError("give --vo or --vo-cmd, not both")
    if vo_cmd is not None:
        check_template(vo_cmd)
        return VoSystem("command", vo_cmd, info={"system": "command"}, note="VO: --vo-cmd")
    if vo is None:
        return None
    if vo == "orbslam3":
        return orbslam3_system(orb_vocabulary, orb_speed)
    if vo == "dso":
        return dso_system(dso_bin)
    raise HdrvoError(f"unknown --vo {vo!r}; choose {', '.join(SYSTEMS)}")
