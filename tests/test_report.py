"""``agents.report.make_report``: every figure is written and valid, the report links
them, and the data behind Fig. 3 are the paper's transfer functions."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
from PIL import Image
from test_analysis import _seed_laplace

from agents.baselines import Skyhook
from agents.report import C_SKY_BODE, make_report
from mr_suspension_env import QuarterCarParams
from mr_suspension_env.analysis import frequency_response

FIGURES = (
    "fig3_bode.png",
    "fig5_8_time.png",
    "psd_body_acc.png",
    "rms_bars.png",
    "pareto.png",
    "bump.png",
)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    # A sky-hook of another gain stands in for the learned policy: cheap, and its curves
    # differ from the paper's sky-hook so a mix-up of the two would show.
    out = tmp_path_factory.mktemp("report")
    return make_report(Skyhook(1500.0), out, policy_name="learned", fast=True, command="pytest")


@pytest.fixture(scope="module")
def bode(report):
    with open(report.parent / "fig3_bode.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@pytest.mark.parametrize("name", FIGURES)
def test_figure_is_a_valid_png(report, name):
    path = report.parent / name
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG"
        width, height = im.size
    assert 500 <= width <= 3000 and 300 <= height <= 3000


def test_animation_is_a_small_multi_frame_gif(report):
    path = report.parent / "animation.gif"
    assert path.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert path.stat().st_size < 3e6
    with Image.open(path) as im:
        assert im.n_frames > 1
        assert min(im.size) >= 64
        assert im.info.get("loop") == 0


def test_markdown_embeds_every_figure_and_both_tables(report):
    text = report.read_text()
    assert text.startswith("# ")
    for name in (*FIGURES, "animation.gif", "fig3_bode.csv"):
        assert f"]({name})" in text, name
    assert "## Compared with the paper" in text
    assert "`pytest`" in text  # the command line that produced it
    assert "**not** the standard benchmark" in text  # fast mode says so
    assert "| policy | body acc RMS (m/s²)" in text  # benchmark table
    assert "| policy | peak body acc (m/s²)" in text  # bump table
    for name in ("passive", "skyhook", "learned", "clipped_lqr"):
        assert f"| {name} |" in text
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)  # no metric failed to compute


def test_bode_csv_matches_frequency_response(bode):
    f = bode["freq_hz"]
    assert f[0] == pytest.approx(0.1) and f[-1] == pytest.approx(50.0)
    assert np.all(np.diff(f) > 0)
    picks = [0, len(f) // 3, len(f) // 2, len(f) - 1]
    for c in C_SKY_BODE:
        H1, H2 = frequency_response(QuarterCarParams(), f[picks], c)
        np.testing.assert_allclose(bode[f"H1_abs_csky{c:g}"][picks], np.abs(H1), rtol=1e-12)
        np.testing.assert_allclose(bode[f"H2_abs_csky{c:g}"][picks], np.abs(H2), rtol=1e-12)


def test_bode_csv_matches_seed_laplace_system(bode):
    # Independent of the package: paper eqs. 11-13 solved by hand near the body resonance.
    i = int(np.argmin(np.abs(bode["freq_hz"] - 1.4)))
    s = 2j * np.pi * bode["freq_hz"][i]
    for c in C_SKY_BODE:
        x1, x2, _ = _seed_laplace(s, c)
        assert bode[f"H1_abs_csky{c:g}"][i] == pytest.approx(abs(x1), rel=1e-9)
        assert bode[f"H2_abs_csky{c:g}"][i] == pytest.approx(abs(x2), rel=1e-9)
    # and the curves say what the paper's Fig. 3 says of the body: more C_sky, lower |H2|
    at_body = [bode[f"H2_abs_csky{c:g}"][i] for c in C_SKY_BODE]
    assert np.all(np.diff(at_body) < 0)


def test_policy_name_must_not_shadow_a_baseline(tmp_path):
    with pytest.raises(ValueError, match="policy_name"):
        make_report(Skyhook(), tmp_path, policy_name="skyhook", fast=True)
