"""The fitted Gaussian-process forecasters (`catalog.GP_FIT` files: kernel, hyperparameters,
fit report) as JSON."""

from __future__ import annotations

import json
from pathlib import Path

from adapters.tables import json_safe, significant
from pasture.errors import InputError
from pasture.gp.forecast import GPForecaster
from pasture.gp.regression import FitReport
from pasture.registry import get_kernel


#: Significant digits of the stored hyperparameters and fit report: the forecasts, plans and
#: scores downstream use these, so the last bits by which another CPU's fit differs (1e-14)
#: never reach them, nor the file's hash in dvc.lock.
THETA_DIGITS = 9


def save_gp(path: Path, forecaster: GPForecaster, options: dict[str, str],
            report: FitReport) -> None:
    theta = {name: significant(value, THETA_DIGITS) for name, value in forecaster.theta.items()}
    description = {"kernel": forecaster.kernel.name, "options": options, "theta": theta,
                   "prior": forecaster.prior, "points": forecaster.points,
                   "delta": forecaster.delta, "cell_m": forecaster.cell_m,
                   "fit": json_safe(report.to_json(), THETA_DIGITS)}   # its figures alike
    path.write_text(json.dumps(description, indent=2, sort_keys=True) + "\n")


def load_gp(path: Path) -> GPForecaster:
    """The fitted GP forecaster of one `gp_fit` output file."""
    try:
        d = json.loads(path.read_text())
        return GPForecaster(get_kernel(d["kernel"], **d["options"]), d["theta"], d["prior"],
                            int(d["points"]), int(d["delta"]), float(d["cell_m"]))
    except FileNotFoundError:
        raise InputError(str(path), "no fitted GP here; `dvc repro gp_fit` fits it") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(str(path), f"not a fitted GP description ({exc})") from None
