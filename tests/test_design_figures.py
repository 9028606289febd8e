"""The design figure: one colour per arm (the Okabe-Ito palette, in the design's order), each
within participant joined across the arms, the omnibus p-value above each panel."""

from __future__ import annotations

import re

from PIL import Image

from lfdtui.analysis.design_figures import ARM_COLOURS, arm_colours, design_figure
from lfdtui.analysis.designs import between_arms, within_arms
from test_analysis_designs import SCORE, TIED, between_rows, within_three


def svg_styles(path, kind: str) -> list[str]:
    return re.findall(kind + r": (#[0-9a-f]{6})", path.read_text(encoding="utf-8"))


def test_each_arm_has_its_own_colour_in_the_designs_order():
    assert arm_colours(("adaptive", "random", "none")) == {
        "adaptive": "#0072B2",
        "random": "#E69F00",
        "none": "#009E73",
    }
    assert len(set(ARM_COLOURS)) == 6


def test_a_between_figure_draws_every_arm_in_its_colour_and_joins_nobody(tmp_path):
    rows = between_rows()
    png, svg = design_figure(
        rows, [SCORE, TIED], between_arms(rows, [SCORE, TIED]), "Three arms", tmp_path / "arms"
    )
    fills = svg_styles(svg, "fill")
    for colour in ("#0072b2", "#e69f00", "#009e73"):
        # per panel: the box and one dot per participant with a value (19 and 16 of them)
        assert (
            fills.count(colour)
            == {"#0072b2": 2 + 6 + 5, "#e69f00": 2 + 6 + 5, "#009e73": 2 + 7 + 6}[colour]
        )
    assert "#808080" not in svg_styles(svg, "stroke")
    text = svg.read_text(encoding="utf-8")
    assert "p = 0.007 **" in text and "Kruskal-Wallis" in text
    with Image.open(png) as image:
        assert image.size[0] > 500 and image.size[1] > 300


def test_a_within_figure_joins_each_participants_values(tmp_path):
    rows = within_three()
    _, svg = design_figure(
        rows,
        [SCORE],
        within_arms(rows, [SCORE]),
        "Within",
        tmp_path / "within",
        mark="SIMULATED DATA",
    )
    assert svg_styles(svg, "stroke").count("#808080") == 9
    text = svg.read_text(encoding="utf-8")
    assert "Friedman" in text and "p = 0.001 **" in text and "SIMULATED DATA" in text
