"""Progress lines of long steps: what was done, the time so far and about how long is left."""

from __future__ import annotations

import re

from adapters.stage import Progress


def test_each_line_names_the_step_and_says_how_long_is_left(capsys):
    progress = Progress(3, "evaluate delta 1")
    progress.advance(note="simvp (40 forecasts)")
    progress.advance(note="persistence (40 forecasts)")
    progress.advance(note="climatology (40 forecasts)")
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 3
    assert re.fullmatch(r"evaluate delta 1: 1/3 simvp \(40 forecasts\) \(\d+\.\d s, about \d+ s "
                        r"left\)", lines[0])
    assert re.fullmatch(r"evaluate delta 1: 3/3 climatology \(40 forecasts\) \(\d+\.\d s\)",
                        lines[2])


def test_a_long_count_reports_every_tenth_and_an_early_stop_says_why(capsys):
    progress = Progress(100, "train@1-simvp (epochs)")
    for _ in range(35):
        progress.advance()
    progress.finish("stopped early after epoch 35 of 100: no better validation loss for 4 "
                    "epochs; best epoch 31 (validation loss 0.033)")
    lines = capsys.readouterr().err.splitlines()
    assert [re.search(r": (\d+/100) ", line).group(1) for line in lines[:3]] == \
        ["10/100", "20/100", "30/100"]
    assert lines[-1].startswith("train@1-simvp (epochs): stopped early after epoch 35 of 100: ")
