"""The figures' shared conventions: maps north up in metres, deployment days off the error axis,
the lead box plot with its error panel."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from adapters.figures import (MAP_X_LABEL, MAP_Y_LABEL, draw_map, in_metres, lead_boxplot_figure,
                              season_figure)


def _drawn_axes(draw) -> list:
    """The axes of the figure `draw` saves (figures close theirs once written)."""
    captured = {}
    original = plt.Figure.savefig

    def keep(self, *args, **kwargs):
        captured["axes"] = list(self.axes)
        return original(self, *args, **kwargs)

    plt.Figure.savefig = keep
    try:
        draw()
    finally:
        plt.Figure.savefig = original
    return captured["axes"]


def test_a_map_is_drawn_north_up_in_metres():
    """x (the first axis) across to the east, y up to the north, the extent in metres."""
    image = np.zeros((4, 2))
    image[3, 0] = 1.0                       # the east end of the grid, its south row
    figure, axis = plt.subplots()
    shown = draw_map(axis, image, (0.5, 1.5))
    assert shown.get_extent() == [0.0, 2.0, 0.0, 3.0]
    assert (axis.get_xlabel(), axis.get_ylabel()) == (MAP_X_LABEL, MAP_Y_LABEL)
    drawn = shown.get_array()
    assert drawn.shape == (2, 4) and drawn[0, 3] == 1.0   # row 0 of the image is the south
    plt.close(figure)
    assert in_metres(np.array([0, 3]), 0.5).tolist() == [0.25, 1.75]


def test_the_season_figure_keeps_its_deployment_ticks_off_the_error_axis(tmp_path):
    dates = pd.date_range("2019-05-01", periods=30)
    flown = np.zeros((1, 30))
    flown[0, ::7] = 1
    traces = {name: SimpleNamespace(nowcast_rmse_mm=np.full((1, 30), level),
                                    forecast_rmse_mm=np.full((1, 30), level + 2), flown=flown)
              for name, level in (("adaptive", 5.0), ("every_7_days", 6.0))}
    axes = _drawn_axes(lambda: season_figure(dates, traces, tmp_path / "season.png"))
    nowcast, _, flights = axes[:3]
    assert nowcast.get_ylim()[0] >= 0          # nothing drawn below an error of 0
    assert [t.get_text() for t in flights.get_yticklabels()] == ["adaptive", "every_7_days"]
    assert (tmp_path / "season.png").stat().st_size > 0


def test_the_lead_box_plot_shows_each_forecasters_error_of_the_field_mean(tmp_path):
    rng = np.random.default_rng(0)
    truth = [rng.normal(100, 5, 6) for _ in range(8)]
    biased = SimpleNamespace(truth_means=truth, field_means=[t + 3.0 for t in truth])
    fewer = truth[:3]                        # a forecaster scored on fewer origins (the GPs)
    exact = SimpleNamespace(truth_means=fewer, field_means=list(fewer))
    axes = _drawn_axes(lambda: lead_boxplot_figure({"biased": biased, "exact": exact}, 1,
                                                   tmp_path / "lead.png"))
    error_axis = axes[1]
    lines = {line.get_label(): line.get_ydata() for line in error_axis.get_lines()}
    assert np.allclose(lines["biased"], 3.0) and np.allclose(lines["exact"], 0.0)
    assert "forecast - true field mean" in error_axis.get_ylabel()
