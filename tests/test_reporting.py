"""The findings report: verdicts read off paired intervals, the comparison series, and the two
renderings (the HTML drawn in a headless Chromium)."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from adapters.report import Bullets, Figure, Heading, Paragraph, Table, html_page, markdown
from adapters.report import series_chart
from browser import headless_page
from pasture.reporting.findings import (
    CONTRADICTS,
    HOLDS,
    NOT_SEPARABLE,
    Evidence,
    paired_verdict,
    planning_findings,
    season_findings,
)
from pasture.reporting.series import distinct_means, long_series, mean_with_interval


@pytest.mark.parametrize(("interval", "expects_negative", "verdict"), [
    ((-2.0, -0.5), True, HOLDS), ((0.5, 2.0), True, CONTRADICTS),
    ((-0.4, 0.7), True, NOT_SEPARABLE), ((0.5, 2.0), False, HOLDS),
    ((-2.0, -0.5), False, CONTRADICTS), ((0.0, 1.0), True, NOT_SEPARABLE)])
def test_a_paired_interval_that_includes_zero_separates_nothing(interval, expects_negative,
                                                                verdict):
    assert paired_verdict(interval, expects_negative) == verdict


def _trials(rng: np.random.Generator, shift: dict[str, float], n: int = 12) -> pd.DataFrame:
    """Plan trials where each policy's error is a shared per-trial level plus its shift."""
    level = rng.normal(12.0, 4.0, n)
    rows = []
    for policy, offset in shift.items():
        w1 = np.nan if policy == "no_deployment" else 5.0
        for trial in range(n):
            rows.append({"policy": policy, "w1": w1, "trial": trial,
                         "post_error_mm": level[trial] + offset + rng.normal(0, 0.2),
                         "utility": 100.0 + 10 * offset + rng.normal(0, 1.0)})
    return pd.DataFrame(rows)


def _paired(table: pd.DataFrame, ours: str, other: str) -> dict:
    difference = (table[table.policy == ours].post_error_mm.to_numpy()
                  - table[table.policy == other].post_error_mm.to_numpy())
    half = 2.2 * difference.std(ddof=1) / np.sqrt(len(difference))
    return {"mean_difference_mm": difference.mean(), "trials": len(difference),
            "ci_95_mm": [difference.mean() - half, difference.mean() + half]}


def test_planning_findings_follow_the_trials_not_the_labels():
    """The intermittent policy 3 mm worse than the heuristic on every trial contradicts the
    paper; the variance-reduction one equal to the heuristic cannot be told apart from it."""
    table = _trials(np.random.default_rng(3), {"intermittent": 3.0, "heuristic": 0.0,
                                               "intermittent_submodular": 0.0,
                                               "no_deployment": 2.0})
    plan = {"w1_5": {"paired_tests": {
        "intermittent_vs_heuristic": _paired(table, "intermittent", "heuristic"),
        "intermittent_submodular_vs_heuristic": _paired(table, "intermittent_submodular",
                                                        "heuristic")}}}
    findings = {f.claim: f for f in planning_findings(plan, table, 5.0)}
    after = next(f for claim, f in findings.items() if claim.startswith("After deployment"))
    assert after.verdict == CONTRADICTS and "+3.0" in after.ours
    ours = next(f for claim, f in findings.items() if "variance-reduction" in claim)
    assert ours.verdict == NOT_SEPARABLE
    utility = next(f for claim, f in findings.items() if "utility" in claim)
    assert utility.verdict == HOLDS   # its utility here rises with its error: it collects more
    assert all(e.n == 12 for f in findings.values() for e in f.evidence)


def test_the_season_finding_reports_the_paired_months():
    season = {"paired_vs_every_7_days": {"adaptive": {
        "mean_difference_mm": -0.8, "ci95": [-1.2, -0.3], "n": 15}}}
    (finding,) = season_findings(season)
    assert finding.verdict == HOLDS
    assert finding.evidence[0].text() == (
        "-0.8 mm [-1.2, -0.3] (paired 95%), n = 15 "
        "(`metrics/season.json: paired_vs_every_7_days.adaptive`)")


def test_series_are_long_sorted_and_drop_a_mean_drawn_twice():
    frames = {"b": pd.DataFrame({"lead": [1, 2], "rmse_mm": [3.0, 4.0]}),
              "a": pd.DataFrame({"lead": [1, 2], "rmse_mm": [1.0, 2.0]})}
    table = long_series(frames, "lead", "rmse_mm")
    assert table["series"].tolist() == ["a", "a", "b", "b"]
    assert table["rmse_mm"].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert distinct_means(["simvp", "simvp_uncalibrated", "simvp_no_ue"]) == [
        "simvp", "simvp_no_ue"]


def test_a_mean_with_interval_is_the_t_interval_and_one_value_has_none():
    table = pd.DataFrame({"policy": ["p"] * 4 + ["q"], "days": [2] * 5,
                          "post_error_mm": [1.0, 2.0, 3.0, 4.0, 7.0]})
    curve = mean_with_interval(table, "policy", "days", "post_error_mm").set_index("series")
    half = 3.182446 * np.std([1, 2, 3, 4], ddof=1) / 2
    assert curve.loc["p", "post_error_mm"] == 2.5 and curve.loc["p", "n"] == 4
    assert curve.loc["p", "high"] - 2.5 == pytest.approx(half, rel=1e-6)
    assert curve.loc["q", "low"] == curve.loc["q", "high"] == 7.0


@pytest.fixture()
def report_blocks(tmp_path):
    chart = tmp_path / "reports" / "figures" / "points.png"
    chart.parent.mkdir(parents=True)
    frame = pd.DataFrame({"trial": [0, 1, 2, 0, 1, 2], "post_error_mm": [5, 6, 4, 7, 8, 9.0],
                          "series": ["a"] * 3 + ["b"] * 3})
    series_chart(frame, "trial", "post_error_mm", chart, title="t", x_label="trial",
                 y_label="mm", points=True)
    return [Heading("Report <1>", 1), Paragraph("**bold** and `code` & more"),
            Bullets(("one", "two")), Table(("a", "b"), (("1", "2"),)),
            Figure(chart, "Fig. 1: points")], tmp_path


def test_markdown_links_figures_relative_to_its_folder(report_blocks):
    blocks, root = report_blocks
    relative = [b if not isinstance(b, Figure) else Figure(b.path.relative_to(root), b.caption)
                for b in blocks]
    text = markdown(relative, root.relative_to(root) / "reports")
    assert "![Fig. 1: points](figures/points.png)" in text
    assert "| a | b |\n|---|---|\n| 1 | 2 |" in text and "- one\n- two" in text


def test_the_html_page_is_self_contained_and_every_figure_draws(report_blocks, tmp_path):
    blocks, _ = report_blocks
    page_file = tmp_path / "findings.html"
    page_file.write_text(html_page(blocks, "findings"))
    text = page_file.read_text()
    assert "<script" not in text and not re.search(r"(src|href)=\"(https?:|//)", text)
    assert "&lt;1&gt;" in text and "<strong>bold</strong>" in text and "<code>code</code>" in text
    with headless_page() as page:
        page.goto(page_file.as_uri())
        sizes = page.evaluate("Array.from(document.images).map(i => i.naturalWidth)")
    assert len(sizes) == 1 and sizes[0] > 100


def test_evidence_without_an_interval_says_so_by_leaving_it_out():
    assert Evidence("m: k", 2.5, "mm", 15).text() == "2.5 mm, n = 15 (`m: k`)"
