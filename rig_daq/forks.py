"""The product's worker processes (the catalog's queries, the service's test) forked from multiprocessing's
fork server, which has imported their libraries once (rig_daq.preload): a fork is ready in ~0.1 s, where a
fresh interpreter spends about a second of CPU on those imports before it can answer.

Not a fork of the service itself: it has threads, and a fork copies only the forking one. The server is
one per process (multiprocessing's), so a process that hosts several services (a test suite's worker)
starts it once; it ends with that process. Linux only (what a forked process is given back of its
asker's is read from /proc, as plc_sim.zygote does); elsewhere (Windows, macOS) None: each process is a
fresh interpreter, as before.
"""

from __future__ import annotations

import multiprocessing
import sys
from multiprocessing.context import BaseContext

PRELOAD = "rig_daq.preload"


def context() -> BaseContext | None:
    """The fork server's context, its imports set; None where there is none, or not on Linux."""
    if not sys.platform.startswith("linux") or "forkserver" not in multiprocessing.get_all_start_methods():
        return None
    forkserver = multiprocessing.get_context("forkserver")
    forkserver.set_forkserver_preload([PRELOAD])
    return forkserver
