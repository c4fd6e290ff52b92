"""The allocator setting that keeps freed frame-sized buffers between frames."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

# Minor page faults over 20 guided filters of a 752x480 frame, after one warm-up frame.
FAULTS = """
import resource, sys
import numpy as np
from hdrvo_cli.enhancers.heap import keep_freed_buffers
from hdrvo_cli.tone.denoise import guided_denoise
kept = keep_freed_buffers() if sys.argv[1] == "keep" else False
frame = np.random.default_rng(0).random((480, 752), dtype=np.float32)
guided_denoise(frame, 1.0)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    guided_denoise(frame, 1.0)
print(kept, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str, env: dict[str, str] | None = None) -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", FAULTS, mode], capture_output=True, text=True,
                         check=True, env=env).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator only")
def test_kept_buffers_are_not_faulted_in_again_each_frame():
    kept, faults_kept = _faults("keep")
    _, faults_default = _faults("default")
    if kept != "True":
        pytest.skip("this C library is not glibc")
    # each frame's ~10 temporaries of 1.4 MB are page-faulted in again when handed back
    assert faults_default > 20 * 300
    assert faults_kept < faults_default / 20


def test_a_users_own_allocator_setting_is_left_alone():
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "131072"}
    assert _faults("keep", env)[0] == "False"
