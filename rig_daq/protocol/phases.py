"""The phases of the alpine-braking test (spec §2), in order."""

from __future__ import annotations

import enum

SET_UP_S = 60.0   # checks, loading and spin-up: about a minute before the free roll starts (progress bars)
# the abort reason of a person's safe stop (REST, the page): what happened; who, with their role, is
# run.json's aborted_by (a viewer may stop a test too, so the reason never names a role)
MANUAL_ABORT = "manual abort"


class Phase(enum.Enum):
    IDLE = "idle"
    CHECKS = "checks"
    LOADING = "loading"
    SPIN_UP = "spin-up"
    FREE_ROLL = "free-roll"
    BRAKING = "braking"
    STOPPING = "stopping"
    DONE = "done"
    ABORTED = "aborted"


# What may follow what: a fault or limit may send any moving phase to STOPPING.
NEXT = {
    Phase.IDLE: {Phase.CHECKS},
    Phase.CHECKS: {Phase.LOADING, Phase.ABORTED, Phase.STOPPING},
    Phase.LOADING: {Phase.SPIN_UP, Phase.STOPPING},
    Phase.SPIN_UP: {Phase.FREE_ROLL, Phase.STOPPING},
    Phase.FREE_ROLL: {Phase.BRAKING, Phase.STOPPING},
    Phase.BRAKING: {Phase.STOPPING},
    Phase.STOPPING: {Phase.DONE, Phase.ABORTED},
    Phase.DONE: set(),
    Phase.ABORTED: set(),
}
