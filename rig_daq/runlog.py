"""run.log: what the libraries under the drivers say during a run (python-snap7's reconnection
attempts, pymodbus's retries, python-can's socket notes), kept in the run folder with their times
instead of mixed into the terminal's progress display. The run's own account stays events.csv."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

RUN_LOG = "run.log"
LIBRARIES = ("snap7", "pymodbus", "can")


@contextmanager
def library_log(folder: Path) -> Iterator[None]:
    """For the duration, the libraries' warnings go to ``folder``/run.log only."""
    handler = logging.FileHandler(folder / RUN_LOG, encoding="utf-8", delay=True)
    handler.setLevel(logging.WARNING)
    form = logging.Formatter("%(asctime)s.%(msecs)03dZ %(levelname)s %(name)s: %(message)s", "%Y-%m-%dT%H:%M:%S")
    form.converter = time.gmtime
    handler.setFormatter(form)
    loggers = [logging.getLogger(name) for name in LIBRARIES]
    before = [lg.propagate for lg in loggers]
    for lg in loggers:
        lg.addHandler(handler)
        lg.propagate = False
    try:
        yield
    finally:
        for lg, propagate in zip(loggers, before, strict=True):
            lg.removeHandler(handler)
            lg.propagate = propagate
        handler.close()
