"""Stage `gp_fit`: the Gaussian-process forecasters' hyperparameters, per kernel and delta.

Each kernel of `gp.kernels` is fitted by maximising the summed exact log marginal likelihood of
one draw of `gp.points` pixels from each of `gp.fit.forecasts` validation-year input windows
(never the test years). Writes one description per kernel and delta (data/gp/fits/), the fit
reports (metrics/gp_fit.json: hyperparameters, likelihood, convergence, bounds hit, jitter)
and one MLflow run; a fit that did not converge is reported there and in the log.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

from adapters import catalog
from adapters.gp_store import save_gp
from adapters.params import Params
from adapters.stage import Progress, run
from adapters.tables import open_heightmaps, staged_outputs, write_json
from adapters.tracking import StageRun, flat_metrics
from pasture.errors import InputError
from pasture.forecasting.archive import Archive
from pasture.gp.forecast import GPForecaster, fit_forecaster
from pasture.registry import get_kernel
from pasture.gp.regression import GPError
from pasture.days import calendar_days
from pasture.prediction.sequences import climatology_table, sequence_starts


def main(params: Params, tracked: StageRun) -> None:
    torch.set_num_threads(params.train.loop.threads)
    settings, alpha = params.gp, params.sequences.alpha
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    days_of_year = calendar_days(maps.index["date"])
    climatology = climatology_table(maps.index)
    archive = Archive(maps.heights, days_of_year, maps.grid.square_cell_m)
    fits, reports, timings = {}, {}, {}
    progress = Progress(len(params.sequences.deltas) * len(settings.kernels), "gp_fit (fits)")
    for delta in params.sequences.deltas:
        starts = sequence_starts(maps.index, "validation", alpha, delta)
        if len(starts) == 0:
            raise InputError(str(catalog.HEIGHTMAPS), f"delta {delta}: the validation years "
                             f"hold no sequence of {2 * alpha} frames to fit the GP on")
        chosen = starts[np.unique(np.linspace(0, len(starts) - 1,
                                              settings.fit.forecasts).astype(int))]
        windows = [(inputs.maps_mm, inputs.days_of_year) for inputs in
                   (archive.inputs(int(start), alpha, delta, alpha) for start in chosen)]
        for name, options in settings.kernels.items():
            base = GPForecaster(get_kernel(name, **options), {}, settings.prior,
                                settings.points, delta, maps.grid.square_cell_m)
            started = time.perf_counter()
            try:
                fitted, report = fit_forecaster(base, windows, climatology,
                                                np.random.default_rng((settings.fit.seed, delta)),
                                                settings.fit.max_iterations)
            except GPError as exc:
                raise InputError(str(catalog.HEIGHTMAPS), f"GP {name} at delta {delta}: "
                                 f"{exc}") from None
            key = f"{name}-delta{delta}"
            timings[f"seconds_fit.{key}"] = time.perf_counter() - started
            if not report.converged:
                print(f"gp_fit: warning: {key} did not converge ({report.message}, "
                      f"{report.iterations} iterations)", file=sys.stderr)
            fits[key] = (fitted, options, report)
            progress.advance(note=key)
            reports[key] = report.to_json() | {"windows": [int(s) for s in chosen]}
    print("gp_fit: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()), file=sys.stderr)
    with staged_outputs() as outputs:
        folder = outputs.path(catalog.GP_FITS)
        folder.mkdir(parents=True)
        for key, (fitted, options, report) in fits.items():
            save_gp(folder / catalog.GP_FIT(kernel=fitted.kernel.name,
                                            delta=fitted.delta).name, fitted, options, report)
        write_json(reports, outputs.path(catalog.GP_FIT_METRICS))
    tracked.log_metrics(flat_metrics({k: {"log_marginal_likelihood": r["log_marginal_likelihood"],
                              "converged": float(r["converged"]), **r["theta"]}
                          for k, r in reports.items()}) | timings)
    tracked.log_artifacts([catalog.GP_FIT_METRICS])


if __name__ == "__main__":
    run(main, tracked="gp_fit")
