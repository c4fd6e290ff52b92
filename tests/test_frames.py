"""Frame sources and sinks: round trips, natural order, formats, depth, laziness, atomicity."""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from io_support import copy_frames, euroc_names, read_folder

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.frames import Frame, natural_key, open_sink, open_source
from hdrvo_cli.frames.atomic import partial_path
from hdrvo_cli.frames.y4m import Y4mHeader, planes_to_image
from hdrvo_cli.imageconv import to_gray, to_uint


def _copy_through(src, dst, **sink_options) -> None:
    with open_source(src) as source, open_sink(dst, like=source, **sink_options) as sink:
        for frame in source:
            sink.write(frame)


def _frames(path) -> list[np.ndarray]:
    with open_source(path) as source:
        return [f.image for f in source]


def _as8(images) -> list[np.ndarray]:
    return [to_uint(i, 8) for i in images]


def test_natural_key_orders_numbers_by_value():
    names = ["frame_10.png", "frame_2.png", "Frame_1.png", "frame_002b.png", "frame_1.png"]
    assert sorted(names, key=natural_key) == [
        "Frame_1.png",
        "frame_1.png",
        "frame_2.png",
        "frame_002b.png",
        "frame_10.png",
    ]


def test_folder_source_natural_order_ignores_non_images(tmp_path):
    for value, name in [(10, "frame_10.png"), (2, "frame_2.png"), (1, "frame_1.png")]:
        cv2.imwrite(str(tmp_path / name), np.full((4, 6), value, np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    cv2.imwrite(str(tmp_path / ".hidden.png"), np.zeros((4, 6), np.uint8))
    with open_source(tmp_path) as source:
        frames = list(source)
    assert source.kind == "folder" and source.count == 3
    assert [f.name for f in frames] == ["frame_1.png", "frame_2.png", "frame_10.png"]
    assert [round(float(f.image[0, 0]) * 255) for f in frames] == [1, 2, 10]
    assert [f.index for f in frames] == [0, 1, 2]


def test_png_folder_round_trip_is_bit_exact(euroc_dir, tmp_path):
    copy_frames(euroc_dir, tmp_path / "in", 4)
    _copy_through(tmp_path / "in", tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        p.name for p in (tmp_path / "in").iterdir()
    )
    for a, b in zip(read_folder(tmp_path / "in"), read_folder(tmp_path / "out"), strict=True):
        assert a.dtype == b.dtype == np.uint8 and np.array_equal(a, b)


@pytest.mark.parametrize("extension", [".png", ".tif", ".pgm", ".bmp", ".ppm", ".jpg"])
def test_image_formats_decode(euroc_dir, tmp_path, extension):
    reference = cv2.imread(str(euroc_names(euroc_dir, 1)[0]), cv2.IMREAD_GRAYSCALE)
    pixels = cv2.cvtColor(reference, cv2.COLOR_GRAY2BGR) if extension == ".ppm" else reference
    cv2.imwrite(str(tmp_path / f"f{extension}"), pixels)
    (frame,) = _frames(tmp_path)
    decoded = to_uint(frame if frame.ndim == 2 else frame[:, :, 0], 8)
    if extension == ".jpg":
        assert np.abs(decoded.astype(int) - reference).mean() < 2.0
    else:
        assert np.array_equal(decoded, reference)


def test_colour_png_decodes_as_rgb(tmp_path):
    bgr = np.zeros((5, 7, 3), np.uint8)
    bgr[:, :, 2] = 200  # red in OpenCV's BGR order
    cv2.imwrite(str(tmp_path / "c.png"), bgr)
    with open_source(tmp_path) as source:
        (frame,) = list(source)
    assert frame.image.shape == (5, 7, 3) and frame.bit_depth == 8
    assert to_uint(frame.image, 8)[0, 0].tolist() == [200, 0, 0]


def _sixteen_bit_folder(euroc_dir: Path, folder: Path, count: int) -> list[np.ndarray]:
    folder.mkdir()
    rng = np.random.default_rng(0)
    images = []
    for i, p in enumerate(euroc_names(euroc_dir, count)):
        base = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE).astype(np.uint16) * 257
        image = (base + rng.integers(0, 257, base.shape)).astype(np.uint16)
        cv2.imwrite(str(folder / f"{i:03d}.png"), image)
        images.append(image)
    return images


def test_sixteen_bit_keeps_range_and_maps_to_eight(euroc_dir, tmp_path):
    originals = _sixteen_bit_folder(euroc_dir, tmp_path / "in", 2)
    with open_source(tmp_path / "in") as source:
        assert [f.bit_depth for f in source] == [16, 16]
    _copy_through(tmp_path / "in", tmp_path / "out16", bit_depth=16)
    _copy_through(tmp_path / "in", tmp_path / "out8")
    for original, kept, mapped in zip(
        originals, read_folder(tmp_path / "out16"), read_folder(tmp_path / "out8"), strict=True
    ):
        assert kept.dtype == np.uint16 and np.array_equal(kept, original)
        expected = np.rint(original.astype(np.float64) / 65535 * 255).astype(np.uint8)
        assert mapped.dtype == np.uint8 and np.abs(mapped.astype(int) - expected).max() <= 1
        assert (mapped == expected).mean() > 0.999


def test_zip_round_trip_is_bit_exact(euroc_dir, tmp_path):
    copy_frames(euroc_dir, tmp_path / "in", 3)
    _copy_through(tmp_path / "in", tmp_path / "seq.zip")
    with zipfile.ZipFile(tmp_path / "seq.zip") as archive:
        assert sorted(archive.namelist()) == sorted(p.name for p in (tmp_path / "in").iterdir())
    with open_source(tmp_path / "seq.zip") as source:
        assert source.kind == "zip" and source.count == 3
    assert all(
        np.array_equal(a, b)
        for a, b in zip(
            read_folder(tmp_path / "in"), _as8(_frames(tmp_path / "seq.zip")), strict=True
        )
    )


@pytest.mark.parametrize("suffix", [".mkv", ".avi", ".mp4", ".mov"])
def test_lossless_video_round_trip_is_bit_exact(euroc_dir, tmp_path, suffix):
    copy_frames(euroc_dir, tmp_path / "in", 3)
    video = tmp_path / f"seq{suffix}"
    _copy_through(tmp_path / "in", video, fps=20)
    with open_source(video) as source:
        assert source.kind == "video" and source.fps == pytest.approx(20)
        frames = list(source)
    assert [f.name for f in frames] == ["frame_000000.png", "frame_000001.png", "frame_000002.png"]
    assert frames[1].timestamp == pytest.approx(0.05)
    # FFV1 decodes gray; ffmpeg's h264 decoder returns 4:0:0 as yuvj420p, read as equal RGB
    assert all(f.image.ndim == (2 if suffix in (".mkv", ".avi") else 3) for f in frames)
    grays = [to_gray(f.image) for f in frames]
    for a, b in zip(read_folder(tmp_path / "in"), _as8(grays), strict=True):
        assert np.array_equal(a, b)


def test_sixteen_bit_ffv1_round_trip_is_bit_exact(euroc_dir, tmp_path):
    originals = _sixteen_bit_folder(euroc_dir, tmp_path / "in", 2)
    _copy_through(tmp_path / "in", tmp_path / "seq.mkv", bit_depth=16, fps=20)
    with open_source(tmp_path / "seq.mkv") as source:
        frames = list(source)
    assert [f.bit_depth for f in frames] == [16, 16]
    for original, frame in zip(originals, frames, strict=True):
        assert np.array_equal(to_uint(frame.image, 16), original)


def test_lossy_video_is_close(euroc_dir, tmp_path):
    copy_frames(euroc_dir, tmp_path / "in", 3)
    _copy_through(tmp_path / "in", tmp_path / "seq.mp4", lossless=False, fps=20)
    for a, b in zip(
        read_folder(tmp_path / "in"), _as8(map(to_gray, _frames(tmp_path / "seq.mp4"))), strict=True
    ):
        assert not np.array_equal(a, b)
        assert np.abs(a.astype(int) - b).mean() < 3.0


@pytest.mark.parametrize("bit_depth,colour", [(8, "mono"), (16, "mono"), (8, "420")])
def test_y4m_file_round_trip_is_bit_exact(euroc_dir, tmp_path, bit_depth, colour):
    originals = (
        _sixteen_bit_folder(euroc_dir, tmp_path / "in", 2)
        if bit_depth == 16
        else [cv2.imread(str(p), 0) for p in copy_frames(euroc_dir, tmp_path / "in", 2)]
    )
    y4m = tmp_path / "seq.y4m"
    _copy_through(tmp_path / "in", y4m, bit_depth=bit_depth, fps=20, y4m_colour=colour)
    header = y4m.read_bytes().split(b"\n", 1)[0].decode()
    assert header.startswith("YUV4MPEG2 W752 H480 F20:1")
    assert header.endswith(
        {(8, "mono"): "Cmono", (16, "mono"): "Cmono16"}.get(
            (bit_depth, colour), "C420jpeg XCOLORRANGE=FULL"
        )
    )
    with open_source(y4m) as source:
        frames = list(source)
    assert source.fps == 20 and [f.bit_depth for f in frames] == [bit_depth] * 2
    for original, frame in zip(originals, frames, strict=True):
        gray = frame.image if frame.image.ndim == 2 else to_gray(frame.image)
        assert np.array_equal(to_uint(gray, bit_depth), original)


def test_y4m_colour_conversion_limited_and_full_range():
    planes = [
        np.array([[16, 235], [126, 81]], np.uint8),
        np.full((1, 1), 128, np.uint8),
        np.full((1, 1), 128, np.uint8),
    ]
    limited = Y4mHeader(2, 2, None, "420", 8, full_range=False)
    rgb = planes_to_image(planes, limited)
    assert rgb.shape == (2, 2, 3)
    assert rgb[0, 0].tolist() == [0.0, 0.0, 0.0] and np.allclose(rgb[0, 1], 1.0)
    assert np.allclose(rgb[1, 0], (126 - 16) / 219)
    red = [
        np.full((2, 2), 81, np.uint8),
        np.full((1, 1), 90, np.uint8),
        np.full((1, 1), 240, np.uint8),
    ]  # BT.601 limited-range pure red
    assert np.allclose(planes_to_image(red, limited)[0, 0], [1.0, 0.0, 0.0], atol=0.01)
    full = Y4mHeader(2, 2, None, "420", 8, full_range=True)
    assert np.allclose(planes_to_image(planes, full)[0, 1], 235 / 255)


def test_euroc_layout_is_detected_with_timestamps(euroc_dir):
    with open_source(euroc_dir) as source:
        assert source.kind == "euroc" and source.count == 95
        assert source.fps == pytest.approx(20.0, rel=1e-3)
        first = next(iter(source))
    assert first.name == "1403715273262142976.png"
    assert first.timestamp == pytest.approx(1403715273.262143, abs=1e-6)


def test_euroc_layout_is_mirrored(euroc_dir, tmp_path):
    cam = tmp_path / "seq" / "mav0" / "cam0"
    frames = copy_frames(euroc_dir, cam / "data", 4)
    rows = (euroc_dir / "cam0" / "data.csv").read_text().splitlines(keepends=True)[:5]
    (cam / "data.csv").write_text("".join(rows))
    (cam / "sensor.yaml").write_bytes((euroc_dir / "cam0" / "sensor.yaml").read_bytes())
    _copy_through(tmp_path / "seq", tmp_path / "out", format="tif")
    out = tmp_path / "out" / "mav0" / "cam0"
    assert sorted(p.name for p in (out / "data").iterdir()) == [
        p.with_suffix(".tif").name for p in frames
    ]
    assert (out / "data.csv").read_text() == "".join(rows).replace(".png", ".tif")
    assert (out / "sensor.yaml").read_bytes() == (cam / "sensor.yaml").read_bytes()


def test_rpg_listing_layout_is_mirrored(slider_dir, tmp_path):
    with open_source(slider_dir) as source:
        assert source.kind == "listed" and source.count == 87
        frames = list(source)
    assert frames[1].name == "frame_00000001.png"
    assert frames[1].timestamp == pytest.approx(0.038766001)
    _copy_through(slider_dir, tmp_path / "out", format="pgm")
    out = tmp_path / "out"
    assert {p.name for p in out.iterdir()} == {"images", "images.txt", "calib.txt"}
    listing = (slider_dir / "images.txt").read_text().replace(".png", ".pgm")
    assert (out / "images.txt").read_text() == listing
    assert (out / "calib.txt").read_bytes() == (slider_dir / "calib.txt").read_bytes()
    assert len(list((out / "images").glob("*.pgm"))) == 87


def _dso(euroc_dir, root, count, zipped=False):
    from io_support import make_dso

    return make_dso(euroc_dir, root, count, zipped=zipped)


@pytest.mark.parametrize("zipped", [False, True])
def test_dso_layout_is_mirrored(euroc_dir, tmp_path, caplog, zipped):
    seq = _dso(euroc_dir, tmp_path / "seq", 3, zipped=zipped)
    with open_source(seq) as source:
        assert source.kind == "dso" and source.fps == pytest.approx(20.0)
    with caplog.at_level(logging.INFO, logger="hdrvo"):
        _copy_through(seq, tmp_path / "out")
    out = tmp_path / "out"
    expected = {"camera.txt", "times.txt", "images.zip" if zipped else "images"}
    assert {p.name for p in out.iterdir()} == expected
    times = (seq / "times.txt").read_text().splitlines()
    assert (out / "times.txt").read_text().splitlines() == [
        " ".join(line.split()[:2]) for line in times
    ]
    assert (out / "camera.txt").read_bytes() == (seq / "camera.txt").read_bytes()
    assert "not copying pcalib.txt and vignette.png" in caplog.text
    assert "exposure column is dropped" in caplog.text
    images = _frames(out / "images.zip") if zipped else _frames(out / "images")
    assert all(
        np.array_equal(a, b)
        for a, b in zip(
            _as8(_frames(seq / ("images.zip" if zipped else "images"))), _as8(images), strict=True
        )
    )


def test_sources_are_lazy(euroc_dir, tmp_path):
    copy_frames(euroc_dir, tmp_path / "in", 3)
    with open_source(tmp_path / "in") as source:
        frames = iter(source)
        next(frames)
        for p in sorted((tmp_path / "in").iterdir())[1:]:
            p.write_bytes(b"overwritten after the first frame was read")
        with pytest.raises(HdrvoError, match="cannot decode image .*"):
            next(frames)


def test_skip_bad_skips_and_counts(euroc_dir, tmp_path, caplog):
    copy_frames(euroc_dir, tmp_path / "in", 3)
    bad = sorted((tmp_path / "in").iterdir())[1]
    bad.write_bytes(bad.read_bytes()[:200])
    with caplog.at_level(logging.WARNING, logger="hdrvo"):
        with open_source(tmp_path / "in", skip_bad=True) as source:
            frames = list(source)
    assert [f.index for f in frames] == [0, 2] and source.skipped == 1
    assert bad.name in caplog.text


def test_resume_keeps_frames_already_written(euroc_dir, tmp_path):
    copy_frames(euroc_dir, tmp_path / "in", 4)
    with open_source(tmp_path / "in") as source, open_sink(tmp_path / "out") as sink:
        for frame in list(source)[:2]:
            sink.write(frame)
    with pytest.raises(HdrvoError, match="already exists"):
        open_sink(tmp_path / "out")
    with open_source(tmp_path / "in") as source, open_sink(tmp_path / "out", resume=True) as sink:
        decisions = [sink.resumed(f) or sink.write(f) or False for f in source]
    assert decisions == [True, True, False, False] and (sink.kept, sink.written) == (2, 2)


def test_single_image_in_and_out_is_bit_exact(euroc_dir, tmp_path):
    (image,) = copy_frames(euroc_dir, tmp_path / "in", 1)
    with open_source(image) as source:
        frames = list(source)
    assert source.kind == "image" and source.count == 1 and frames[0].name == image.name
    _copy_through(image, tmp_path / "out.png")
    assert np.array_equal(cv2.imread(str(tmp_path / "out.png"), 0), cv2.imread(str(image), 0))
    _copy_through(image, tmp_path / "folder")  # a name without an image extension: a folder
    assert [p.name for p in (tmp_path / "folder").iterdir()] == [image.name]


@pytest.mark.parametrize("name", ["out.mp4", "out.y4m", "-"])
def test_format_is_refused_for_a_stream_output(tmp_path, name):
    path = name if name == "-" else tmp_path / name
    with pytest.raises(HdrvoError, match="video or y4m stream"):
        open_sink(path, format="png")
    assert not (tmp_path / name).exists()


def test_image_output_refuses_what_one_file_cannot_hold(euroc_dir, tmp_path):
    images = copy_frames(euroc_dir, tmp_path / "in", 2)
    with open_source(tmp_path / "in") as source:
        with pytest.raises(HdrvoError, match="input has 2 frames"):
            open_sink(tmp_path / "out.png", like=source)
    with open_source(images[0]) as source:
        with pytest.raises(HdrvoError, match="does not match"):
            open_sink(tmp_path / "out.png", like=source, format="jpg")
        with pytest.raises(HdrvoError, match="cannot hold 16-bit"):
            open_sink(tmp_path / "out.jpg", like=source, bit_depth=16)
    frame = Frame(np.zeros((4, 4), np.float32), "a.png", 0)
    with pytest.raises(HdrvoError, match="more than one frame"):  # a source of unknown length
        with open_sink(tmp_path / "out.png") as sink:
            sink.write(frame)
            sink.write(frame)
    assert not (tmp_path / "out.png").exists()


def test_failed_zip_leaves_nothing_and_partials_are_cleaned(tmp_path):
    frame = Frame(np.zeros((4, 4), np.float32), "a.png", 0)
    with pytest.raises(RuntimeError):
        with open_sink(tmp_path / "seq.zip") as sink:
            sink.write(frame)
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    out = tmp_path / "out"
    out.mkdir()
    partial_path(out / "b.png").write_bytes(b"half a frame")
    with open_sink(out, overwrite=True) as sink:
        sink.write(frame)
    assert [p.name for p in out.iterdir()] == ["a.png"]


def test_stale_frames_in_output_are_reported(tmp_path, caplog):
    out = tmp_path / "out"
    out.mkdir()
    cv2.imwrite(str(out / "old.png"), np.zeros((4, 4), np.uint8))
    with caplog.at_level(logging.WARNING, logger="hdrvo"):
        with open_sink(out, overwrite=True) as sink:
            sink.write(Frame(np.zeros((4, 4), np.float32), "new.png", 0))
    assert "1 image files this run did not write" in caplog.text


def test_timestamp_files_that_disagree_with_the_images_stop_unless_ignored(
    euroc_dir, slider_dir, tmp_path, caplog
):
    seq = _dso(euroc_dir, tmp_path / "seq", 3)
    (seq / "times.txt").write_text("00000 0.0\n00001 0.05\n")
    with pytest.raises(HdrvoError, match="has 2 lines for 3 images"):
        open_source(seq)
    with caplog.at_level(logging.INFO, logger="hdrvo"):
        with open_source(seq, timestamps="ignore") as source:
            assert source.kind == "dso" and source.fps is None
            with open_sink(tmp_path / "out", like=source) as sink:
                for frame in source:
                    sink.write(frame)
    assert "ignoring times.txt" in caplog.text
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["camera.txt", "images"]
    assert len(list((tmp_path / "out" / "images").iterdir())) == 3
    listed = tmp_path / "listed"
    (listed / "images").mkdir(parents=True)
    for path in sorted((slider_dir / "images").iterdir())[:3]:
        (listed / "images" / path.name).write_bytes(path.read_bytes())
    rows = (slider_dir / "images.txt").read_text().splitlines(keepends=True)
    (listed / "images.txt").write_text("".join(rows[:2] + rows[5:7]))
    with pytest.raises(HdrvoError, match=r"4 rows for 3 images .*1 images without a row, 2 rows"):
        open_source(listed)
    with open_source(listed, timestamps="ignore") as source:
        assert source.kind == "listed" and [f.timestamp for f in source] == [None] * 3


@pytest.mark.parametrize("format", ["tif", "pgm", "bmp"])
def test_lossless_format_round_trip_is_bit_exact(euroc_dir, tmp_path, format):
    copy_frames(euroc_dir, tmp_path / "in", 2)
    _copy_through(tmp_path / "in", tmp_path / "out", format=format)
    written = sorted((tmp_path / "out").iterdir())
    assert [p.suffix for p in written] == [f".{format}"] * 2
    assert all(
        np.array_equal(a, b)
        for a, b in zip(read_folder(tmp_path / "in"), _as8(_frames(tmp_path / "out")), strict=True)
    )
