"""``scapekit figures``: the paper's Figs. 3–9 as PNGs, their numbers in figures.json and README.md."""

import json
import math

import numpy as np
import pytest
from PIL import Image

from scapekit.paper import PAPER_FIGURES, TEST_POSES, WEIGHT_METHODS, write_paper_figures


def _numbers(value):
    """Every number in a JSON value (bools excluded)."""
    if isinstance(value, dict):
        for v in value.values():
            yield from _numbers(v)
    elif isinstance(value, list):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield value


@pytest.fixture(scope="module")
def figures(model, tmp_path_factory):
    from scapekit.fit import FitOptions

    out = tmp_path_factory.mktemp("figures")
    lines = []
    numbers = write_paper_figures(out, model=model, scan_verts=15_000,
                                  fit_options=FitOptions(max_rounds=3, min_rounds=3), progress=lines.append)
    return out, numbers, lines


def test_every_figure_is_a_real_picture(figures):
    out, _, _ = figures
    for name, _, _ in PAPER_FIGURES:
        with Image.open(out / name) as image:
            assert image.format == "PNG"
            assert image.width >= 600 and image.height >= 500, (name, image.size)
            pixels = np.asarray(image.convert("L"), dtype=float)
        # not blank: a body (dark) and background (white) both take up real area
        assert (pixels < 200).mean() > 0.03 and (pixels > 250).mean() > 0.2, name


def test_figures_json_holds_finite_numbers_for_every_figure(figures):
    out, numbers, _ = figures
    saved = json.loads((out / "figures.json").read_text())
    assert saved == json.loads(json.dumps(numbers))
    for name, _, _ in PAPER_FIGURES:
        key = name.split("_")[0]
        assert saved[key]["summary"], key
        values = list(_numbers(saved[key]))
        assert values and all(math.isfinite(v) for v in values), key
    assert saved["fig4"]["eq6_mean_mm"] > 0 and saved["fig4"]["n_joints_graded"] > 10
    assert set(saved["fig8"]["posed_mean_mm"]) == {*WEIGHT_METHODS, "eq7_printed"}
    for method in saved["fig8"]["posed_mean_mm"]:
        assert set(saved["fig8"]["posed_mean_mm"][method]) == set(TEST_POSES)
    assert all(math.isfinite(v) for v in _numbers(saved["timings_s"]))


def test_reshapes_achieve_what_was_asked(figures):
    _, numbers, _ = figures
    for key in ("fig5", "fig7"):
        done = [v for v in numbers[key]["variants"] if "refused" not in v]
        assert done, key
        for v in done:
            for attribute in v["change_cm"]:
                assert v["achieved_cm"][attribute] == pytest.approx(v["requested_cm"][attribute], abs=0.5)


def test_stride_follows_leg_length(figures):
    _, numbers, _ = figures
    walkers = numbers["fig9"]["walkers"]
    legs = [w["leg_length_cm"] for w in walkers]
    strides = [w["stride_cm"] for w in walkers]
    assert legs == sorted(legs) and strides == sorted(strides) and strides[0] < strides[-1]
    assert all(w["speed_m_s"] > 0 for w in walkers)


def test_readme_has_one_line_per_figure_and_progress_printed_the_numbers(figures):
    out, numbers, lines = figures
    readme = (out / "README.md").read_text()
    for name, paper, _ in PAPER_FIGURES:
        [line] = [row for row in readme.splitlines() if f"`{name}`" in row]
        assert paper in line and numbers[name.split("_")[0]]["summary"] in line
        assert any(name in message and numbers[name.split("_")[0]]["summary"] in message for message in lines)


def test_cli_parses_figures_and_refuses_a_tiny_scan(tmp_path, capsys):
    from scapekit.cli import build_parser, cmd_figures, main

    args = build_parser().parse_args(["figures", "-o", str(tmp_path), "--bodies", "40", "--scan-verts", "15000"])
    assert args.func is cmd_figures and args.bodies == 40 and args.scan_verts == 15_000
    assert main(["figures", "-o", str(tmp_path / "out"), "--scan-verts", "100"]) == 2
    assert "--scan-verts" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
