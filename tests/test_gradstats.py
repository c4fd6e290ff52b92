"""gradstats: per-frame metrics, two-sequence gain, heatmaps, plot, CSV/JSON, the command."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from rich.console import Console

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.frames.atomic import atomic_write
from hdrvo_cli.gradients import gradient_information, shim_gradient_information
from hdrvo_cli.gradstats import (
    GainMeter,
    difference_heatmap,
    mean_gain,
    measure,
    plot_stats,
    render_tables,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _euroc(euroc_dir: Path, count: int = 6) -> list[tuple[str, np.ndarray]]:
    files = sorted((euroc_dir / "cam0" / "data").glob("*.png"))[:count]
    return [(f.name, cv2.imread(str(f), 0).astype(np.float32) / 255) for f in files]


def _darkened(frames: list[tuple[str, np.ndarray]], factor: float = 0.5):
    """The frames scaled by ``factor`` and re-quantized to 8 bits, as a darker camera would."""
    return [(n, np.rint(im * 255 * factor).astype(np.float32) / 255) for n, im in frames]


def _jet(level: int) -> tuple[int, int, int]:
    """OpenCV's jet colour of one 8-bit level, as RGB."""
    bgr = cv2.applyColorMap(np.array([[level]], dtype=np.uint8), cv2.COLORMAP_JET)[0, 0]
    return int(bgr[2]), int(bgr[1]), int(bgr[0])


# --- measuring ---------------------------------------------------------------------------


def test_single_sequence_values_and_summary(euroc_dir: Path) -> None:
    frames = _euroc(euroc_dir)
    stats = measure(frames, sources=("cam0",))
    expected = [gradient_information(im) for _, im in frames]
    assert [r.value for r in stats.rows] == pytest.approx(expected)
    assert [r.name for r in stats.rows] == [n for n, _ in frames]
    assert stats.columns() == ["paper_in"]
    summary = stats.summary()["paper_in"]
    assert summary["mean"] == pytest.approx(np.mean(expected))
    assert summary["median"] == pytest.approx(np.median(expected))
    assert summary["min"] == min(expected) and summary["max"] == max(expected)


def test_metric_options_reach_the_metric(euroc_dir: Path) -> None:
    frames = _euroc(euroc_dir, 2)
    stats = measure(frames, metric="shim", params={"delta": 0.11, "lam": 10.0})
    assert stats.params == {"delta": 0.11, "lam": 10.0}
    assert stats.rows[0].value == pytest.approx(shim_gradient_information(frames[0][1], 0.11, 10))


def test_gain_against_darkened_copy(euroc_dir: Path) -> None:
    """Halving intensities divides g(y) by 4: the gain of the darkened copy is about 0.25."""
    frames = _euroc(euroc_dir)
    dark = _darkened(frames)
    stats = measure(frames, dark, sources=("cam0", "dark"))
    assert stats.compared and stats.columns() == ["paper_in", "paper_other", "ratio", "diff"]
    for row, (_, image) in zip(stats.rows, dark, strict=True):
        assert row.other == pytest.approx(gradient_information(image))
        assert row.ratio == pytest.approx(0.25, rel=0.03)
        assert row.diff == pytest.approx(row.other - row.value) and row.diff < 0
    assert stats.summary()["ratio"]["mean"] == pytest.approx(0.25, rel=0.03)
    # the reverse comparison is a gain of about 4
    reverse = measure(dark, frames)
    assert reverse.mean_gain() == pytest.approx(4.0, rel=0.03)


@pytest.mark.parametrize("metric", ["shim", "zhang"])
def test_gain_direction_for_other_metrics(euroc_dir: Path, metric: str) -> None:
    frames = _euroc(euroc_dir, 3)
    stats = measure(frames, _darkened(frames, 0.3), metric=metric)
    assert all(r.ratio < 1.0 for r in stats.rows)


@pytest.mark.parametrize(("n_in", "n_other", "shorter"), [(4, 3, "OTHER"), (3, 4, "IN")])
def test_mismatched_lengths_raise(euroc_dir: Path, n_in: int, n_other: int, shorter: str) -> None:
    frames = _euroc(euroc_dir, 4)
    with pytest.raises(HdrvoError, match=f"{shorter} ends after 3 frames.*same frame count"):
        measure(frames[:n_in], frames[:n_other], sources=("IN", "OTHER"))


def test_mismatched_sizes_raise(euroc_dir: Path) -> None:
    frames = _euroc(euroc_dir, 2)
    small = [(n, cv2.resize(im, (376, 240))) for n, im in frames]
    with pytest.raises(HdrvoError, match="differs in size"):
        measure(frames, small)


def test_empty_sequence_raises() -> None:
    with pytest.raises(HdrvoError, match="no frames"):
        measure([], sources=("empty/",))


def test_zero_gradient_input_has_no_ratio() -> None:
    flat = np.full((8, 8), 0.5, dtype=np.float32)
    edge = flat.copy()
    edge[:, 4:] = 1.0
    stats = measure([("a", flat), ("b", edge)], [("a", edge), ("b", edge)])
    assert stats.rows[0].ratio is None and stats.rows[1].ratio == pytest.approx(1.0)
    assert stats.summary()["ratio"]["mean"] == pytest.approx(1.0)


def test_gain_meter_and_mean_gain(euroc_dir: Path) -> None:
    frames = [im for _, im in _euroc(euroc_dir, 3)]
    dark = [im for _, im in _darkened(list(zip("abc", frames, strict=True)))]
    meter = GainMeter()
    gains = [meter.add(a, b) for a, b in zip(frames, dark, strict=True)]
    assert meter.mean == pytest.approx(np.mean(gains))
    assert meter.mean_in == pytest.approx(np.mean([gradient_information(im) for im in frames]))
    assert meter.mean_out == pytest.approx(np.mean([gradient_information(im) for im in dark]))
    assert mean_gain(frames, dark) == pytest.approx(meter.mean)
    assert GainMeter().mean is None and GainMeter().mean_in is None
    with pytest.raises(HdrvoError, match="differ in length"):
        mean_gain(frames, dark[:2])


# --- exports -----------------------------------------------------------------------------


def test_csv_contents(euroc_dir: Path) -> None:
    frames = _euroc(euroc_dir, 4)
    stats = measure(frames, _darkened(frames), sources=("cam0", "dark"))
    rows = list(csv.DictReader(io.StringIO(stats.to_csv())))
    assert list(rows[0]) == [
        "index",
        "name",
        "other_name",
        "paper_in",
        "paper_other",
        "ratio",
        "diff",
    ]
    assert len(rows) == 4
    for row, stat in zip(rows, stats.rows, strict=True):
        assert int(row["index"]) == stat.index and row["name"] == stat.name
        assert float(row["paper_in"]) == pytest.approx(stat.value)
        assert float(row["ratio"]) == pytest.approx(stat.ratio)
    single = list(csv.DictReader(io.StringIO(measure(frames).to_csv())))
    assert list(single[0]) == ["index", "name", "paper_in"]


def test_json_contents() -> None:
    flat = np.full((8, 8), 0.5, dtype=np.float32)
    edge = flat.copy()
    edge[:, 4:] = 1.0
    stats = measure(
        [("a.png", flat), ("b.png", edge)],
        [("a.png", edge), ("b.png", edge)],
        metric="zhang",
        sources=("in/", "out/"),
    )
    data = json.loads(stats.to_json())
    assert data["metric"] == "zhang" and data["params"] == {"order": 5.0, "percentile": 0.7}
    assert data["sources"] == ["in/", "out/"]
    assert [f["name"] for f in data["frames"]] == ["a.png", "b.png"]
    assert data["frames"][0]["ratio"] is None  # undefined ratio is null, not NaN
    assert data["frames"][1]["ratio"] == pytest.approx(1.0)
    assert set(data["summary"]) == {"zhang_in", "zhang_other", "ratio", "diff"}
    assert set(data["summary"]["ratio"]) == {"mean", "median", "min", "max"}
    assert data["summary"]["zhang_in"]["min"] == 0.0


def test_tables_show_frames_and_summary(euroc_dir: Path) -> None:
    frames = _euroc(euroc_dir, 3)
    stats = measure(frames, _darkened(frames), sources=("cam0", "dark"))
    buffer = io.StringIO()
    console = Console(file=buffer, width=120)
    for table in render_tables(stats):
        console.print(table)
    text = buffer.getvalue()
    assert frames[0][0] in text and "ratio" in text and "median" in text
    assert f"{stats.rows[0].ratio:.3f}" in text


# --- heatmaps and plot -------------------------------------------------------------------


def test_heatmap_colormap_endpoints() -> None:
    flat = np.full((9, 16), 0.5, dtype=np.float32)
    edge = flat.copy()
    edge[:, 8:] = 0.9  # a 102-level step: magnitude 51 levels/px beside the edge, > 30
    more = difference_heatmap(flat, edge)
    less = difference_heatmap(edge, flat)
    same = difference_heatmap(edge, edge)
    assert more.shape == (9, 16, 3) and more.dtype == np.float32
    to8 = lambda rgb: tuple(int(v) for v in np.rint(rgb * 255))  # noqa: E731
    assert to8(more[4, 8]) == _jet(255)  # +30: dark red
    assert to8(less[4, 8]) == _jet(0)  # -30: dark blue
    assert to8(same[4, 8]) == to8(more[4, 2]) == _jet(128)  # 0: the middle of jet
    red, green, blue = _jet(255)
    assert red > 100 and green == 0 and blue == 0
    red, green, blue = _jet(0)
    assert blue > 100 and red == 0 and green == 0
    red, green, blue = _jet(128)
    assert green == 255 and red < 200 and blue < 200


def test_heatmap_is_linear_inside_the_range() -> None:
    flat = np.full((9, 16), 0.5, dtype=np.float32)
    edge = flat.copy()
    edge[:, 8:] = 0.5 + 30.0 / 255.0  # 30-level step: 15 levels/px beside the edge
    heat = difference_heatmap(flat, edge)
    level = int(np.rint((15.0 + 30.0) * 255.0 / 60.0))
    assert tuple(int(v) for v in np.rint(heat[4, 8] * 255)) == _jet(level)


def test_plot_is_png_of_requested_size(euroc_dir: Path, tmp_path: Path) -> None:
    frames = _euroc(euroc_dir, 5)
    stats = measure(frames, _darkened(frames), sources=("cam0", "dark"))
    for size in [(640, 360), (300, 200)]:
        path = tmp_path / f"plot_{size[0]}.png"
        bgr = np.rint(plot_stats(stats, size)[:, :, ::-1] * 255).astype(np.uint8)
        atomic_write(path, cv2.imencode(".png", bgr)[1].tobytes())
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        decoded = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert decoded.shape == (size[1], size[0], 3)
        # both series are drawn: tab10 blue and orange pixels are present
        rgb = decoded[:, :, ::-1].reshape(-1, 3).astype(int)
        for color in [(31, 119, 180), (255, 127, 14)]:
            assert (np.abs(rgb - color).sum(axis=1) < 30).sum() > 50


def test_plot_rejects_tiny_size(euroc_dir: Path) -> None:
    stats = measure(_euroc(euroc_dir, 2))
    with pytest.raises(HdrvoError, match="at least"):
        plot_stats(stats, (100, 50))


# --- the command -------------------------------------------------------------------------


def _write_sequence(folder: Path, frames: list[tuple[str, np.ndarray]]) -> Path:
    folder.mkdir(parents=True)
    for name, image in frames:
        cv2.imwrite(str(folder / name), np.rint(image * 255).astype(np.uint8))
    return folder


@pytest.fixture
def pair(euroc_dir: Path, tmp_path: Path) -> tuple[Path, Path]:
    """Eight EuRoC frames in a folder and the same frames darkened to half, 8-bit PNG."""
    frames = _euroc(euroc_dir, 8)
    return (
        _write_sequence(tmp_path / "cam0", frames),
        _write_sequence(tmp_path / "dark", _darkened(frames)),
    )


def _run(*args: str):
    from click.testing import CliRunner

    from hdrvo_cli.cli import main

    return CliRunner().invoke(main, ["gradstats", *map(str, args)])


def test_cli_compare_writes_all_outputs(pair: tuple[Path, Path], tmp_path: Path) -> None:
    cam0, dark = pair
    out = tmp_path / "out"
    result = _run(
        cam0,
        dark,
        "--csv",
        out / "g.csv",
        "--json",
        out / "g.json",
        "--plot",
        out / "g.png",
        "--plot-size",
        "640x360",
        "--heatmaps",
        out / "heat",
    )
    assert result.exit_code == 0, result.output
    assert "ratio" in result.stdout and "median" in result.stdout
    rows = list(csv.DictReader((out / "g.csv").open()))
    assert len(rows) == 8 and all(float(r["ratio"]) == pytest.approx(0.25, rel=0.03) for r in rows)
    data = json.loads((out / "g.json").read_text())
    assert data["sources"] == [str(cam0), str(dark)]
    assert data["summary"]["ratio"]["mean"] == pytest.approx(0.25, rel=0.03)
    assert cv2.imread(str(out / "g.png")).shape == (360, 640, 3)
    heatmaps = sorted((out / "heat").iterdir())
    assert [p.name for p in heatmaps] == sorted(p.name for p in cam0.iterdir())
    heat = cv2.imread(str(heatmaps[0]))[:, :, ::-1].reshape(-1, 3).astype(int)
    # darker frames lose gradient: more pixels left of jet's middle (blue) than right (red)
    assert (heat[:, 2] > heat[:, 0]).sum() > (heat[:, 0] > heat[:, 2]).sum()


def test_cli_json_to_stdout_is_pure_json(euroc_dir: Path) -> None:
    result = _run(euroc_dir / "cam0", "--json", "-")  # the EuRoC layout, all 95 frames
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["metric"] == "paper" and len(data["frames"]) == 95
    assert data["frames"][0]["name"] == "1403715273262142976.png"


def test_cli_metric_options(pair: tuple[Path, Path]) -> None:
    result = _run(pair[0], "--json", "-", "--metric", "zhang", "--zhang-order", "3")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["metric"] == "zhang" and data["params"] == {"order": 3.0, "percentile": 0.7}


def test_cli_csv_to_stdout(pair: tuple[Path, Path]) -> None:
    result = _run(pair[0], "--csv", "-", "--metric", "shim")
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines()[0] == "index,name,shim_in"
    assert len(result.stdout.splitlines()) == 9


def test_cli_mismatched_count_is_a_clear_error(pair: tuple[Path, Path]) -> None:
    cam0, dark = pair
    sorted(dark.iterdir())[-1].unlink()
    result = _run(cam0, dark)
    assert result.exit_code == 2
    assert "hdrvo: error:" in result.stderr and "same frame count" in result.stderr
    assert "Traceback" not in result.output


def test_cli_refuses_existing_output(pair: tuple[Path, Path], tmp_path: Path) -> None:
    target = tmp_path / "g.json"
    target.write_text("keep")
    result = _run(pair[0], "--json", target)
    assert result.exit_code == 2 and "output exists" in result.stderr
    assert target.read_text() == "keep"
    assert _run(pair[0], "--json", target, "--overwrite").exit_code == 0
    assert json.loads(target.read_text())["metric"] == "paper"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--heatmaps", "heat"], "needs a second sequence"),
        (["--shim-delta", "0.1"], "--shim-delta applies to --metric shim"),
        (["--csv", "-", "--json", "-"], "only one of"),
        (["--plot", "p.png", "--plot-size", "100x50"], "at least"),
    ],
)
def test_cli_option_errors(pair: tuple[Path, Path], tmp_path: Path, extra, message) -> None:
    extra = [str(tmp_path / e) if e in ("heat", "p.png") else e for e in extra]
    result = _run(pair[0], *extra)
    assert result.exit_code == 2 and message in result.stderr, result.output


def test_cli_two_stdin_sources_refused() -> None:
    result = _run("-", "-")
    assert result.exit_code == 2 and "both be standard input" in result.stderr


def test_cli_heatmaps_inside_input_refused(pair: tuple[Path, Path]) -> None:
    cam0, dark = pair
    result = _run(cam0, dark, "--heatmaps", cam0 / "heat")
    assert result.exit_code == 2 and "inside the input" in result.stderr
    assert not (cam0 / "heat").exists()


def test_cli_missing_input(tmp_path: Path) -> None:
    result = _run(tmp_path / "nowhere")
    assert result.exit_code == 2 and "not found" in result.stderr


def test_cli_help_states_operator_and_scale() -> None:
    result = _run("--help")
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    assert "Sobel filter divided by 8" in text and "0-255 scale" in text


def test_cli_zip_against_folder(pair: tuple[Path, Path], tmp_path: Path) -> None:
    """Any frame source works on either side: a zip of the frames equals the folder."""
    import zipfile

    cam0, _ = pair
    archive = tmp_path / "images.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for path in sorted(cam0.iterdir()):
            zf.write(path, path.name)
    result = _run(archive, cam0, "--json", "-")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert len(data["frames"]) == 8
    assert all(f["ratio"] == pytest.approx(1.0) for f in data["frames"])


def test_cli_y4m_on_stdin(pair: tuple[Path, Path]) -> None:
    """``-`` reads a y4m stream from stdin (here the y4m that ``hdrvo enhance`` writes)."""
    from click.testing import CliRunner

    from hdrvo_cli.cli import main

    runner = CliRunner()
    piped = runner.invoke(main, ["enhance", str(pair[0]), "-", "--model", "none"])
    assert piped.exit_code == 0, piped.stderr
    result = runner.invoke(
        main, ["gradstats", "-", str(pair[0]), "--json", "-"], input=piped.stdout_bytes
    )
    assert result.exit_code == 0, result.output
    frames = json.loads(result.stdout)["frames"]
    assert len(frames) == 8 and all(f["ratio"] == pytest.approx(1.0) for f in frames)


def test_cli_16_bit_input_is_on_the_same_scale(pair: tuple[Path, Path], tmp_path: Path) -> None:
    """A 16-bit copy (v * 257) of 8-bit frames measures the same on the 0-255 scale."""
    cam0, _ = pair
    deep = tmp_path / "deep"
    deep.mkdir()
    for path in sorted(cam0.iterdir()):
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.uint16) * 257
        cv2.imwrite(str(deep / path.name), image)
    result = _run(deep, cam0, "--json", "-")
    assert result.exit_code == 0, result.output
    frames = json.loads(result.stdout)["frames"]
    assert all(f["ratio"] == pytest.approx(1.0, rel=1e-5) for f in frames)
