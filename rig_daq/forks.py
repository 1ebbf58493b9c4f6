"""The product's worker processes (the catalog's queries, the service's test) forked from multiprocessing's
fork server, which has imported their libraries once (rig_daq.preload): a fork is ready in ~0.1 s, where a
fresh interpreter spends about a second of CPU on those imports before it can answer.

Not a fork of the service itself: it has threads, and a fork copies only the forking one. The server is
one per process (multiprocessing's), so a process that hosts several services (a test suite's worker)
starts it once; it ends with that process. Linux only (what a forked process is given back of its
asker's is read from /proc, as plc_sim.zygote does); elsewhere (Windows, macOS) None: each process is a
fresh interpreter, as before. None too where TMPDIR is too long for the server's socket (`socket_fits`).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
from multiprocessing import util
from multiprocessing.context import BaseContext

PRELOAD = "rig_daq.preload"
# The fork server listens at TEMP/pymp-XXXXXXXX/listener-XXXXXXXX (multiprocessing.util.get_temp_dir and
# connection.arbitrary_address), and Linux's sun_path holds 108 bytes with its NUL. Python before 3.13.4
# (CPython gh-132124) makes that folder under TMPDIR however long it is: every fork then fails with
# "AF_UNIX path too long" (a start answered 503 under a deep TMPDIR, as a test's tmp_path is).
SUN_PATH_MAX = 107
LISTENER = len("/listener-") + 8
log = logging.getLogger(__name__)
_said = False


def socket_fits() -> bool:
    """Whether the fork server's socket path fits AF_UNIX here (its folder made now if not yet)."""
    global _said
    folder = util.get_temp_dir()   # one per process, removed at its exit; the server would make it anyway
    fits = len(os.fsencode(folder)) + LISTENER <= SUN_PATH_MAX
    if not fits and not _said:
        _said = True
        log.warning("the temporary folder %s is too long for the fork server's socket (AF_UNIX allows %d bytes): "
                    "test and query processes start as fresh interpreters (a shorter TMPDIR forks them)",
                    folder, SUN_PATH_MAX)
    return fits


def context() -> BaseContext | None:
    """The fork server's context, its imports set; None where there is none, not on Linux, or where its
    socket's path would be too long."""
    if not sys.platform.startswith("linux") or "forkserver" not in multiprocessing.get_all_start_methods():
        return None
    if not socket_fits():
        return None
    forkserver = multiprocessing.get_context("forkserver")
    forkserver.set_forkserver_preload([PRELOAD])
    return forkserver
