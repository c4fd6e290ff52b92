"""Every bad-input path of ``hdrvo enhance``: exit status 2, one ``hdrvo: error:`` line that
names the problem, no traceback, and no output left behind where none should be."""

from __future__ import annotations

import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from io_support import copy_frames

from hdrvo_cli.cli import main

HDRVO = [sys.executable, "-c", "from hdrvo_cli.cli import main; main()"]


def _enhance(*args, input=None):
    return CliRunner().invoke(main, ["enhance", *map(str, args), "--no-progress"], input=input)


def _assert_error(result, *fragments):
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    errors = [line for line in result.stderr.splitlines() if line.startswith("hdrvo: error:")]
    assert len(errors) == 1, result.stderr
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


@pytest.fixture
def frames(euroc_dir, tmp_path):
    """A folder of three real 752x480 EuRoC frames."""
    copy_frames(euroc_dir, tmp_path / "in", 3)
    return tmp_path / "in"


def test_missing_input(tmp_path):
    _assert_error(_enhance(tmp_path / "nope", tmp_path / "out"), "input not found", "nope")
    assert not (tmp_path / "out").exists()


def test_empty_input(tmp_path):
    (tmp_path / "empty").mkdir()
    _assert_error(_enhance(tmp_path / "empty", tmp_path / "out"), "no images in", "empty")


def test_empty_folder_hints_at_images_subfolder(frames, tmp_path):
    (tmp_path / "seq").mkdir()
    frames.rename(tmp_path / "seq" / "images")
    _assert_error(_enhance(tmp_path / "seq", tmp_path / "out"), "did you mean", "images")


def test_unsupported_input(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    _assert_error(_enhance(tmp_path / "notes.txt", tmp_path / "out"), "unsupported input")


def test_corrupt_frame_stops_and_names_the_file(frames, tmp_path):
    bad = sorted(frames.iterdir())[1]
    bad.write_bytes(bad.read_bytes()[:300])
    _assert_error(_enhance(frames, tmp_path / "out", "-m", "none"), "cannot decode", bad.name)
    assert len(list((tmp_path / "out").iterdir())) == 1  # the frame before it, complete


def test_skip_bad_continues(frames, tmp_path):
    bad = sorted(frames.iterdir())[1]
    bad.write_bytes(b"\x89PNG not really")
    result = _enhance(frames, tmp_path / "out", "-m", "none", "--skip-bad")
    assert result.exit_code == 0, result.output
    assert f"skipping cannot decode image {bad}" in result.stderr
    assert "skipped 1 unreadable" in result.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        p.name for p in frames.iterdir() if p != bad
    )


def test_mixed_resolutions(frames, tmp_path):
    cv2.imwrite(str(frames / "zzz_small.png"), np.zeros((240, 376), np.uint8))
    _assert_error(_enhance(frames, tmp_path / "out", "-m", "none"), "zzz_small.png", "376x240")


def test_output_inside_input(frames):
    _assert_error(_enhance(frames, frames / "out"), "is inside the input")
    _assert_error(_enhance(frames, frames), "is the input")
    assert not (frames / "out").exists()


def test_input_inside_output(frames, tmp_path):
    _assert_error(_enhance(frames, tmp_path, "--overwrite"), "is inside the output")


def test_output_exists_is_refused_without_overwrite(frames, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    cv2.imwrite(str(out / "keep.png"), np.zeros((2, 2), np.uint8))
    before = {p.name: p.read_bytes() for p in frames.iterdir()}
    _assert_error(_enhance(frames, out), "already exists", "--overwrite")
    assert [p.name for p in out.iterdir()] == ["keep.png"]
    (tmp_path / "v.mkv").write_bytes(b"old")
    _assert_error(_enhance(frames, tmp_path / "v.mkv"), "already exists")
    assert (tmp_path / "v.mkv").read_bytes() == b"old"
    result = _enhance(frames, tmp_path / "v.mkv", "--overwrite", "-m", "none")
    assert result.exit_code == 0 and (tmp_path / "v.mkv").stat().st_size > 1000
    assert {p.name: p.read_bytes() for p in frames.iterdir()} == before  # input untouched


def test_unknown_model(frames, tmp_path):
    _assert_error(_enhance(frames, tmp_path / "out", "-m", "magic"), "unknown model 'magic'")
    _assert_error(_enhance(frames, tmp_path / "out", "-m", "w.pt"), "weights file not found")
    assert not (tmp_path / "out").exists()


def test_unwritable_output(frames, tmp_path):
    (tmp_path / "file").write_text("a file, not a folder")
    _assert_error(_enhance(frames, tmp_path / "file" / "out", "-m", "none"), "file")


def test_full_disk_on_stdout(frames):
    with open("/dev/full", "wb") as full:
        result = subprocess.run(
            HDRVO + ["enhance", str(frames), "-", "-m", "none", "--no-progress"],
            stdout=full,
            stderr=subprocess.PIPE,
        )
    stderr = result.stderr.decode()
    assert result.returncode == 2 and "Traceback" not in stderr, stderr
    assert "hdrvo: error: no space left on device" in stderr


def test_incompatible_output_options(frames, tmp_path):
    _assert_error(
        _enhance(frames, tmp_path / "out", "--format", "jpg", "--bit-depth", "16"), "16-bit"
    )
    _assert_error(_enhance(frames, tmp_path / "v.mkv", "--resume"), "--resume needs a folder")
    _assert_error(_enhance(frames, tmp_path / "v.mp4", "--bit-depth", "16"), ".mkv or .avi")
    _assert_error(_enhance(frames, tmp_path / "v.mp4", "--lossy", "--bit-depth", "16"), "8-bit")


def test_corrupt_containers(tmp_path):
    (tmp_path / "bad.zip").write_bytes(b"PK not a zip")
    _assert_error(_enhance(tmp_path / "bad.zip", tmp_path / "out"), "cannot open zip", "bad.zip")
    (tmp_path / "bad.mp4").write_bytes(b"\x00" * 4096)
    _assert_error(_enhance(tmp_path / "bad.mp4", tmp_path / "out"), "cannot read video")


def test_bad_y4m_on_stdin(tmp_path):
    _assert_error(_enhance("-", tmp_path / "out", input=b""), "standard input is empty")
    _assert_error(_enhance("-", tmp_path / "o2", input=b"P5 6 4 255\n"), "not a y4m stream")
    stream = b"YUV4MPEG2 W4 H2 F10:1 Cmono\nFRAME\n" + bytes(8) + b"FRAME\n" + bytes(5)
    _assert_error(_enhance("-", tmp_path / "o3", "-m", "none", input=stream), "truncated")
    assert len(list((tmp_path / "o3").iterdir())) == 1


def test_bad_timestamps_name_the_file(euroc_dir, tmp_path):
    from io_support import make_dso

    seq = make_dso(euroc_dir, tmp_path / "seq", 2)
    (seq / "times.txt").write_text("00000 zero 8.0\n00001 0.05 8.0\n")
    _assert_error(_enhance(seq, tmp_path / "out"), "times.txt", "'zero' is not a number")


def test_full_disk_while_writing_frames_leaves_no_partial_file(frames, tmp_path, monkeypatch):
    import errno

    from hdrvo_cli.frames import atomic

    real_open = open

    class FullDisk:
        """A file that accepts nothing, as on a full disk (the file itself is created)."""

        def __init__(self, path, mode):
            self.path, self.handle = path, real_open(path, mode)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.handle.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))

    monkeypatch.setattr(atomic, "open", FullDisk, raising=False)
    _assert_error(_enhance(frames, tmp_path / "out", "-m", "none"), "no space left on device")
    assert list((tmp_path / "out").iterdir()) == []


def _snapshot(root):
    """Every file under ``root`` with its bytes (to show an input stayed byte-identical)."""
    return {p: p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(
    ("header", "fragment"),
    [
        (b"YUV4MPEG2 W-5 H0 F30:1\nFRAME\nxx", "-5x0 frame"),
        (b"YUV4MPEG2 W100000 H2 Cmono\n", "100000x2 frame"),
        (b"YUV4MPEG2 W4 H2 Cfoo\nFRAME\n" + bytes(8), "unsupported y4m colour space Cfoo"),
        (b"YUV4MPEG2 W4 H2 C420p99\n", "colour space C420p99"),
        (b"YUV4MPEG2 W4 H2 Cmono", "header line is not terminated"),
    ],
)
def test_malformed_y4m_header_on_stdin(tmp_path, header, fragment):
    _assert_error(_enhance("-", tmp_path / "out", "-m", "none", input=header), fragment)
    assert not (tmp_path / "out").exists()


def test_dso_times_for_fewer_frames_than_images_is_refused(euroc_dir, tmp_path):
    from io_support import make_dso

    seq = make_dso(euroc_dir, tmp_path / "seq", 20)
    times = (seq / "times.txt").read_text().splitlines(keepends=True)
    (seq / "times.txt").write_text("".join(times[:10]))
    before = _snapshot(seq)
    _assert_error(_enhance(seq, tmp_path / "out", "-m", "none"), "times.txt", "10 lines for 20")
    assert not (tmp_path / "out").exists()
    result = _enhance(seq, tmp_path / "out", "-m", "none", "--timestamps", "ignore")
    assert result.exit_code == 0, result.output
    assert "ignoring times.txt" in result.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["camera.txt", "images"]
    assert len(list((tmp_path / "out" / "images").iterdir())) == 20
    assert _snapshot(seq) == before


def test_euroc_and_tum_listings_that_disagree_with_the_images_are_refused(euroc_dir, tmp_path):
    cam = tmp_path / "euroc" / "mav0" / "cam0"
    copy_frames(euroc_dir, cam / "data", 4)
    rows = (euroc_dir / "cam0" / "data.csv").read_text().splitlines(keepends=True)
    (cam / "data.csv").write_text("".join(rows[:4]))  # header + 3 rows
    tum = tmp_path / "tum"
    frames = copy_frames(euroc_dir, tum / "rgb", 3)
    (tum / "rgb.txt").write_text(
        "".join(f"{i * 0.05:.6f} rgb/{p.name}\n" for i, p in enumerate(frames))
        + "0.150000 rgb/missing.png\n0.200000 rgb/gone.png\n"
    )
    for seq, fragment in ((tmp_path / "euroc", "3 rows for 4 images"),
                          (tum, "5 rows for 3 images")):
        before = _snapshot(seq)
        _assert_error(_enhance(seq, tmp_path / "out", "-m", "none"), fragment, "--timestamps")
        assert not (tmp_path / "out").exists() and _snapshot(seq) == before
    result = _enhance(tum, tmp_path / "out", "-m", "none", "--timestamps", "ignore")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["rgb"]


def test_truncated_video_warns_where_it_ends_and_strict_refuses(tmp_path):
    from hdrvo_cli.frames.video import VideoWriter

    writer = VideoWriter(tmp_path / "full.mkv", 30.0, 8, lossless=True)
    rng = np.random.default_rng(0)
    for _ in range(20):
        writer.write(rng.random((48, 64), dtype=np.float32))
    writer.close()
    data = (tmp_path / "full.mkv").read_bytes()
    (tmp_path / "half.mkv").write_bytes(data[: len(data) // 2])
    result = _enhance(tmp_path / "half.mkv", tmp_path / "out", "-m", "none")
    assert result.exit_code == 0, result.output
    warnings = [line for line in result.stderr.splitlines() if "hdrvo: warning:" in line]
    assert len(warnings) == 1, result.stderr
    ended = re.search(r"ended early, at frame (\d+) of the 20 ", warnings[0])
    assert ended and 0 < int(ended[1]) < 20, warnings[0]
    assert len(list((tmp_path / "out").iterdir())) == int(ended[1])
    full = _enhance(tmp_path / "full.mkv", tmp_path / "o2", "-m", "none")
    assert full.exit_code == 0 and "warning" not in full.stderr
    _assert_error(_enhance(tmp_path / "half.mkv", tmp_path / "o3", "-m", "none", "--strict"),
                  f"ended early, at frame {ended[1]} of the 20")
    assert (tmp_path / "half.mkv").read_bytes() == data[: len(data) // 2]
