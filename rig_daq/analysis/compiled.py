"""Where numba keeps the compiled annealing cost.

numba caches next to the source (``__pycache__``); an install that is read-only there (a
systemd unit with ``ProtectSystem=strict``, a system-wide venv) would compile in every process,
about 9 s each. So unless ``NUMBA_CACHE_DIR`` is set (the unit sets it under the service's state
folder), a read-only install caches in the user's cache folder instead. Must run before numba is
imported: fastcost.py imports this first. ``python -m rig_daq.analysis.fastcost`` compiles (or
loads) the cost once; the lab's `rig-daq serve` starts it in the background at start-up.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def cache_dir() -> Path:
    """Where the compiled cost is kept (NUMBA_CACHE_DIR is set to it when numba's default is not writable)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    if os.access(PACKAGE, os.W_OK) and (not (PACKAGE / "__pycache__").exists()
                                        or os.access(PACKAGE / "__pycache__", os.W_OK)):
        return PACKAGE / "__pycache__"
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    os.environ["NUMBA_CACHE_DIR"] = str(base / "rig-daq" / "numba")
    return Path(os.environ["NUMBA_CACHE_DIR"])


CACHE_DIR = cache_dir()
