"""pcse (LINGRA's host library) imported without writing outside the repository.

pcse writes settings, a log file and a demo database under `$HOME/.pcse` when first imported,
prints a banner and reconfigures the root logger; `load_pcse` confines all three. Call it
before `pasture.history.lingra.simulate_site`.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import sys
from pathlib import Path
from types import ModuleType


def load_pcse(state_dir: Path) -> ModuleType:
    """Import pcse with its `~/.pcse` inside `state_dir`, its log file off and our loggers kept.

    pcse picks its home from HOME only when USER is set, else from the temp directory; it also
    calls `logging.config.dictConfig(disable_existing_loggers=True)`.
    """
    if "pcse" in sys.modules:
        return sys.modules["pcse"]
    state_dir.mkdir(parents=True, exist_ok=True)
    saved = {name: os.environ.get(name) for name in ("HOME", "USER")}
    loggers = {
        name: logger.disabled
        for name, logger in logging.root.manager.loggerDict.items()
        if isinstance(logger, logging.Logger)
    }
    root_handlers = list(logging.root.handlers)
    root_level = logging.root.level
    os.environ["HOME"] = str(state_dir)
    os.environ["USER"] = saved["USER"] or "pasture"
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import pcse
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        for handler in list(logging.root.handlers):
            if handler not in root_handlers:
                logging.root.removeHandler(handler)
                handler.close()
        logging.root.setLevel(root_level)
        for name, disabled in loggers.items():
            logging.getLogger(name).disabled = disabled
    logging.getLogger("pcse").setLevel(logging.ERROR)
    return pcse
