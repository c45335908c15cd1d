"""What every stage shares: params, clean errors, tracking and progress."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from adapters import catalog
from adapters.params import ParamsError, load_params
from adapters.tracking import declared_lineage, stage_run
from pasture.errors import InputError


def run(main: Callable[..., None], tracked: str | None = None) -> None:
    """Entry point of `python -m stages.<name>`: a bad input or params file ends the stage with
    a one-paragraph message and exit code 2 instead of a traceback; nothing is written then.

    With `tracked` (the stage's name in dvc.yaml) the stage runs inside its MLflow run, opened
    before the work with the inputs and params sections dvc.yaml declares for it, and `main`
    gets `(params, run)`."""
    try:
        params = load_params()
        if tracked is None:
            main(params)
            return
        inputs, sections = declared_lineage(tracked, params.model_dump(mode="json"))
        with stage_run(params.tracking.experiment, tracked, sections, inputs,
                       catalog.LOCK_FILE) as active:
            main(params, active)
    except (InputError, ParamsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


class Progress:
    """A progress bar on a terminal; elsewhere (DVC under Prefect, CI logs) a line per ~10%,
    which the Prefect flow forwards to its run logger. Each line gives the steps done, what the
    last one was (`note`), the time elapsed and about how long is left at the pace so far."""

    def __init__(self, total: int, label: str) -> None:
        self.total, self.label, self.done = total, label, 0
        self._started = time.perf_counter()
        self._step = max(1, total // 10)
        self._next_report = self._step
        self._bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, file=sys.stderr)

    def advance(self, steps: int = 1, note: str | None = None) -> None:
        self.done += steps
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note)
            self._bar.update(steps)
            if self.done >= self.total:
                self._bar.close()
        elif self.done >= self._next_report or self.done >= self.total:
            self._next_report = (self.done // self._step + 1) * self._step
            print(self.line(note), file=sys.stderr, flush=True)

    def line(self, note: str | None = None) -> str:
        """`label: done/total note (elapsed s, about left s left)`."""
        elapsed = time.perf_counter() - self._started
        left = elapsed / self.done * max(self.total - self.done, 0) if self.done else 0.0
        remaining = f", about {left:.0f} s left" if self.done < self.total else ""
        what = f" {note}" if note else ""
        return f"{self.label}: {self.done}/{self.total}{what} ({elapsed:.1f} s{remaining})"

    def finish(self, message: str) -> None:
        """End before `total` (an early stop), saying why."""
        if self._bar is not None:
            self._bar.close()
        elapsed = time.perf_counter() - self._started
        print(f"{self.label}: {message} ({elapsed:.1f} s)", file=sys.stderr, flush=True)
