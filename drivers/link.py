"""The state of a device's link on the clock's time scale: up or down, and every outage so far.

One record per device (the PLC's S7 link, the load cell's Modbus link): the drivers keep it, the
protocol reads it for its gap markers and its silent-source monitors.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Outage:
    lost_at: float
    regained_at: float | None = None


@dataclass
class Link:
    connected: bool = False
    outages: list[Outage] = field(default_factory=list)
    answered_at: float | None = None     # the last time the device answered

    @property
    def lost_at(self) -> float | None:
        return self.outages[-1].lost_at if self.outages and self.outages[-1].regained_at is None else None

    @property
    def regained_at(self) -> float | None:
        return self.outages[-1].regained_at if self.outages else None

    def mark_lost(self, t: float) -> None:
        if self.connected or not self.outages or self.outages[-1].regained_at is not None:
            self.outages.append(Outage(t))
        self.connected = False

    def mark_regained(self, t: float) -> None:
        if self.outages and self.outages[-1].regained_at is None:
            self.outages[-1].regained_at = t
        self.connected = True

    def answered(self, t: float) -> None:
        """The device answered at ``t``: the link is up (an outage, if one was open, ends)."""
        if not self.connected:
            self.mark_regained(t)
        self.answered_at = t

    def down_for_s(self, now: float) -> float:
        lost = self.lost_at
        return 0.0 if lost is None else now - lost
