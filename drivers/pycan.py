"""python-can, imported without its MF4 log format: ``from drivers.pycan import can`` (and cantools,
whose tester imports python-can: ``from drivers.pycan import cantools``, so that it finds this one).

python-can loads asammdf for its MF4 reader and writer whenever asammdf is installed (we install it
for our own MDF4 export), about 1 s of import in every process that talks CAN: the service, the
simulator's scan loop, each `rig-daq` command. We never log CAN to MF4 (frames go to the run's CSVs),
so python-can is imported as if asammdf were absent, the way its own optional import expects
(``sys.modules[name] = None`` makes ``import name`` raise ImportError); asammdf itself imports as
usual afterwards.
"""

from __future__ import annotations

import sys

if "can" not in sys.modules and "asammdf" not in sys.modules:
    sys.modules["asammdf"] = None  # type: ignore[assignment]
    try:
        import can
    finally:
        del sys.modules["asammdf"]
else:
    import can

import cantools  # noqa: E402  (after python-can: cantools.tester imports it, which would load asammdf)

__all__ = ["can", "cantools"]
