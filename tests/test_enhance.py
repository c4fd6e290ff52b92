"""hdrvo enhance: the pipeline, option routing, layouts end to end, resume, pipes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
import pytest
from io_support import copy_frames, make_dso, read_folder

from hdrvo_cli.enhance import enhance_frames, enhance_sequence, enhancer_options
from hdrvo_cli.enhancers.registry import Enhancer
from hdrvo_cli.frames import Frame, open_source
from hdrvo_cli.gradients import gradient_information
from hdrvo_cli.imageconv import to_float, to_uint

HDRVO = [sys.executable, "-c", "from hdrvo_cli.cli import main; main()"]
FFMPEG = imageio_ffmpeg.get_ffmpeg_exe()


class TemporalMean(Enhancer):
    """A real recurrent enhancer: exponential moving average of the frames seen since reset."""

    name = "temporal-mean"
    recurrent = True

    def __init__(self, weight: float = 0.5) -> None:
        self.weight, self.state, self.resets = weight, None, 0

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if self.state is None:
            self.state = image.copy()
        else:
            self.state = self.weight * image + (1 - self.weight) * self.state
        return self.state.astype(np.float32)

    def reset(self) -> None:
        self.state, self.resets = None, self.resets + 1


def test_enhancer_options_route_to_the_right_enhancers():
    kwargs = dict(clip_limit=2.0, tiles=4, device="cpu", precision="bf16", threads=1)
    assert enhancer_options("clahe", **kwargs) == {"clip_limit": 2.0, "tiles": 4}
    assert enhancer_options("ghe", **kwargs) == {}
    assert enhancer_options("none", **kwargs) == {}
    net = {"device": "cpu", "precision": "bf16", "threads": 1}
    assert enhancer_options("small-lstm", **kwargs) == net
    assert enhancer_options("models/x.pt", **kwargs) == net


def _frames(values, shape=(2, 3)):
    return [Frame(np.full(shape, v, np.float32), f"{i}.png", i) for i, v in enumerate(values)]


def test_enhance_frames_converts_to_gray_and_resets_state():
    rgb = Frame(np.dstack([np.full((2, 2), c, np.float32) for c in (1.0, 0.0, 0.0)]), "c.png", 0)
    (out,) = enhance_frames([rgb], TemporalMean())
    assert out.image.shape == (2, 2) and np.allclose(out.image, 0.299)
    assert (out.name, out.index) == ("c.png", 0)

    enhancer = TemporalMean()
    outs = [f.image[0, 0] for f in enhance_frames(_frames([0.0, 1.0, 1.0, 0.0]), enhancer, 2)]
    assert outs == [0.0, 0.5, 1.0, 0.5] and enhancer.resets == 2

    enhancer = TemporalMean()
    frames = _frames([0.0, 1.0]) + [Frame(np.ones((4, 4), np.float32), "big.png", 2)]
    outs = [float(f.image[0, 0]) for f in enhance_frames(frames, enhancer)]
    assert outs == [0.0, 0.5, 1.0] and enhancer.resets == 2  # first frame, then the new size


def test_skipped_frames_still_feed_a_recurrent_state():
    enhancer = TemporalMean()
    out = list(enhance_frames(_frames([0.0, 1.0, 1.0]), enhancer, skip=lambda f: f.index < 2))
    assert [f.index for f in out] == [2] and float(out[0].image[0, 0]) == 0.75


def test_clahe_folder_to_folder_matches_opencv(euroc_dir, tmp_path):
    inputs = copy_frames(euroc_dir, tmp_path / "in", 3)
    report = enhance_sequence(tmp_path / "in", tmp_path / "out", "clahe", progress=False)
    clahe = cv2.createCLAHE(3.0, (8, 8))
    for src, out in zip(inputs, read_folder(tmp_path / "out"), strict=True):
        assert np.array_equal(out, clahe.apply(cv2.imread(str(src), cv2.IMREAD_GRAYSCALE)))
    assert (report.frames_written, report.frames_kept, report.frames_skipped) == (3, 0, 0)
    assert report.fps > 0 and report.gradient_out > report.gradient_in > 0
    ratios = [
        gradient_information(to_float(out)) / gradient_information(to_float(cv2.imread(str(p), 0)))
        for p, out in zip(inputs, read_folder(tmp_path / "out"), strict=True)
    ]
    assert report.gradient_gain == pytest.approx(np.mean(ratios), rel=1e-6)
    assert report.gradient_in == pytest.approx(
        np.mean([gradient_information(to_float(cv2.imread(str(p), 0))) for p in inputs])
    )


def test_clahe_options_are_passed(euroc_dir, tmp_path):
    (src,) = copy_frames(euroc_dir, tmp_path / "in", 1)
    enhance_sequence(
        tmp_path / "in", tmp_path / "out", "clahe", clip_limit=1.5, tiles=4, progress=False
    )
    expected = cv2.createCLAHE(1.5, (4, 4)).apply(cv2.imread(str(src), cv2.IMREAD_GRAYSCALE))
    assert np.array_equal(read_folder(tmp_path / "out")[0], expected)


def test_resume_of_a_recurrent_model_matches_an_uninterrupted_run(euroc_dir, tmp_path):
    copy_frames(euroc_dir, tmp_path / "in", 5)
    enhance_sequence(tmp_path / "in", tmp_path / "full", TemporalMean(0.3), progress=False)
    enhance_sequence(tmp_path / "in", tmp_path / "cut", TemporalMean(0.3), progress=False)
    for p in sorted((tmp_path / "cut").iterdir())[2:]:
        p.unlink()  # as if interrupted after two frames
    report = enhance_sequence(
        tmp_path / "in", tmp_path / "cut", TemporalMean(0.3), resume=True, progress=False
    )
    assert (report.frames_kept, report.frames_written) == (2, 3)
    for a, b in zip(read_folder(tmp_path / "full"), read_folder(tmp_path / "cut"), strict=True):
        assert np.array_equal(a, b)


def test_sixteen_bit_input_mapping(tmp_path):
    (tmp_path / "in").mkdir()
    ramp = np.tile(np.arange(0, 65536, 256, dtype=np.uint16), (4, 1))
    cv2.imwrite(str(tmp_path / "in" / "r.png"), ramp)
    enhance_sequence(tmp_path / "in", tmp_path / "o8", "none", progress=False)
    enhance_sequence(tmp_path / "in", tmp_path / "o16", "none", bit_depth=16, progress=False)
    (eight,), (sixteen,) = read_folder(tmp_path / "o8"), read_folder(tmp_path / "o16")
    assert np.array_equal(sixteen, ramp)
    assert np.array_equal(eight, np.rint(ramp / 65535 * 255).astype(np.uint8))


def _run(args, **kwargs):
    return subprocess.run(HDRVO + args, capture_output=True, **kwargs)


def test_dso_pipeline_from_the_command_line(euroc_dir, tmp_path):
    seq = make_dso(euroc_dir, tmp_path / "seq", 4)
    result = _run(["enhance", str(seq), str(tmp_path / "out"), "--model", "ghe"])
    assert result.returncode == 0, result.stderr.decode()
    assert result.stdout == b""
    log = result.stderr.decode()
    assert "not copying pcalib.txt and vignette.png" in log and "wrote 4 frames" in log
    out = tmp_path / "out"
    assert sorted(p.name for p in (out / "images").iterdir()) == [f"{i:05d}.png" for i in range(4)]
    assert all(len(line.split()) == 2 for line in (out / "times.txt").read_text().splitlines())
    for src, dst in zip(read_folder(seq / "images"), read_folder(out / "images"), strict=True):
        assert np.array_equal(dst, cv2.equalizeHist(src))


def test_euroc_dataset_mirrors_from_the_command_line(euroc_dir, tmp_path):
    result = _run(["enhance", str(euroc_dir), str(tmp_path / "out"), "-m", "none"])
    assert result.returncode == 0, result.stderr.decode()
    cam = tmp_path / "out" / "cam0"
    assert (cam / "data.csv").read_bytes() == (euroc_dir / "cam0" / "data.csv").read_bytes()
    assert (cam / "sensor.yaml").read_bytes() == (euroc_dir / "cam0" / "sensor.yaml").read_bytes()
    assert len(list((cam / "data").iterdir())) == 95


def _numbered_copies(euroc_dir: Path, folder: Path, count: int) -> list[np.ndarray]:
    folder.mkdir()
    images = []
    for i, p in enumerate(copy_frames(euroc_dir, folder.parent / "raw", count)):
        p.rename(folder / f"{i:04d}.png")
        images.append(cv2.imread(str(folder / f"{i:04d}.png"), cv2.IMREAD_GRAYSCALE))
    return images


def test_ffmpeg_pipes_on_both_sides(euroc_dir, tmp_path):
    originals = _numbered_copies(euroc_dir, tmp_path / "in", 4)
    feed = subprocess.Popen(
        [
            FFMPEG,
            "-v",
            "error",
            "-framerate",
            "20",
            "-i",
            str(tmp_path / "in" / "%04d.png"),
            "-pix_fmt",
            "gray",
            "-f",
            "yuv4mpegpipe",
            "-",
        ],
        stdout=subprocess.PIPE,
    )
    enhance = subprocess.Popen(
        HDRVO + ["enhance", "-", "-", "-m", "none"],
        stdin=feed.stdout,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    feed.stdout.close()
    sink = subprocess.run(
        [
            FFMPEG,
            "-v",
            "error",
            "-f",
            "yuv4mpegpipe",
            "-i",
            "-",
            "-c:v",
            "ffv1",
            str(tmp_path / "out.mkv"),
        ],
        stdin=enhance.stdout,
        capture_output=True,
    )
    enhance.stdout.close()
    assert enhance.wait() == 0 and feed.wait() == 0, enhance.stderr.read().decode()
    assert sink.returncode == 0, sink.stderr.decode()
    with open_source(tmp_path / "out.mkv") as source:
        frames = list(source)
    assert source.fps == pytest.approx(20)
    assert all(
        np.array_equal(to_uint(f.image, 8), o) for f, o in zip(frames, originals, strict=True)
    )


def test_colour_y4m_from_ffmpeg_is_read(memorial_dir, tmp_path):
    feed = subprocess.run(
        [
            FFMPEG,
            "-v",
            "error",
            "-i",
            str(memorial_dir / "memorial0068.png"),
            "-pix_fmt",
            "yuv420p",
            "-f",
            "yuv4mpegpipe",
            "-",
        ],
        capture_output=True,
        check=True,
    )
    result = _run(["enhance", "-", str(tmp_path / "out"), "-m", "none"], input=feed.stdout)
    assert result.returncode == 0, result.stderr.decode()
    (out,) = read_folder(tmp_path / "out")
    reference = cv2.imread(str(memorial_dir / "memorial0068.png"), cv2.IMREAD_GRAYSCALE)
    assert out.shape == reference.shape
    assert np.abs(out.astype(int) - reference).mean() < 2.0


def test_y4m_both_ways_and_clean_stdout(euroc_dir, tmp_path):
    originals = [cv2.imread(str(p), 0) for p in copy_frames(euroc_dir, tmp_path / "in", 3)]
    out = _run(["enhance", str(tmp_path / "in"), "-", "-m", "none", "--fps", "20"])
    assert out.returncode == 0, out.stderr.decode()
    header, rest = out.stdout.split(b"\n", 1)
    assert header == b"YUV4MPEG2 W752 H480 F20:1 Ip A1:1 Cmono"
    assert len(rest) == 3 * (len(b"FRAME\n") + 752 * 480)  # frames only: nothing else on stdout
    back = _run(["enhance", "-", str(tmp_path / "back"), "-m", "none"], input=out.stdout)
    assert back.returncode == 0, back.stderr.decode()
    for a, b in zip(originals, read_folder(tmp_path / "back"), strict=True):
        assert np.array_equal(a, b)


def test_memory_stays_constant_over_the_sequence(euroc_dir, tmp_path):
    import tracemalloc

    src = euroc_dir / "cam0" / "data"  # 95 frames; holding them all as float32 needs 137 MB
    tracemalloc.start()
    try:
        enhance_sequence(src, tmp_path / "out", "clahe", progress=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    frame_bytes = 752 * 480 * 4
    assert peak < 12 * frame_bytes, f"peak {peak / 1e6:.1f} MB"


def test_weights_path_runs_a_recurrent_network_and_resumes_exactly(slider_dir, tmp_path):
    import torch

    from hdrvo_cli.nets import build_network
    from hdrvo_cli.nets.weights import save_weights

    torch.manual_seed(0)
    weights = tmp_path / "lstm.pt"
    save_weights(weights, build_network("small-lstm"))
    frames = tmp_path / "in"
    frames.mkdir()
    for p in sorted((slider_dir / "images").glob("*.png"))[:4]:
        (frames / p.name).write_bytes(p.read_bytes())
    options = dict(device="cpu", precision="fp32", progress=False)
    report = enhance_sequence(frames, tmp_path / "full", str(weights), **options)
    assert report.frames_written == 4
    enhance_sequence(frames, tmp_path / "cut", str(weights), **options)
    for p in sorted((tmp_path / "cut").iterdir())[2:]:
        p.unlink()
    resumed = enhance_sequence(frames, tmp_path / "cut", str(weights), resume=True, **options)
    assert (resumed.frames_kept, resumed.frames_written) == (2, 2)
    for a, b in zip(read_folder(tmp_path / "full"), read_folder(tmp_path / "cut"), strict=True):
        assert a.shape == (180, 240) and np.array_equal(a, b)
