"""Word to the technician (`[notify]` in rig.toml): a message when a test ends, written to the data
folder's outbox (rig_daq.notify.outbox) and sent from there by e-mail and to chat webhooks
(rig_daq.notify.sender), never from the test's own thread."""

from __future__ import annotations

import logging
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

from rig_daq.config import RigConfig
from rig_daq.schema import RunMeta

if TYPE_CHECKING:
    from rig_daq.plan import Plan

from .outbox import Message, Outbox

log = logging.getLogger(__name__)
__all__ = ["Message", "Outbox", "RunWarnings", "outbox_of", "tell_ended", "tell_plan_done"]


def outbox_of(data_dir: Path, config: RigConfig) -> Outbox:
    return Outbox(data_dir, config.notify.retry_max_s)


def ended_words(meta: RunMeta, rig: str) -> str:
    power = meta.setpoints.braking_power_w
    what = f"{meta.wheel} at {power:g} W" if power is not None else meta.wheel
    if meta.outcome == "completed":
        return f"rig {rig}: test {meta.id} completed ({what})"
    if meta.outcome == "interrupted":
        return f"rig {rig}: test {meta.id} was interrupted ({what}): the service or the machine stopped during it"
    by = f" by {meta.aborted_by.label}" if meta.aborted_by else ""
    return f"rig {rig}: test {meta.id} aborted{by} ({what}): {meta.abort_reason or 'no reason recorded'}"


def _link(config: RigConfig, run_id: str, page: str = "run") -> str | None:
    """The dashboard's page of a run (or, ``page="plan"``, of a plan) under `[service] public_url`."""
    public = config.service.public_url.rstrip("/")
    return f"{public}/#{page}={quote(run_id)}" if public else None


class RunWarnings:
    """Word while a test runs, each once a run: the model expects a limit within `[notify]
    warn_before_min`, or the data disk will not hold the rest of the test (the status's
    ``disk_low``). Fed each status of the test (the service's supervisor, or `rig-daq run`'s
    progress); never the reason of a stop, which is the test's end."""

    def __init__(self, data_dir: Path, config: RigConfig) -> None:
        self.data_dir, self.config = data_dir, config
        self.warned: set[tuple[str, str]] = set()   # (run id, event)

    def __call__(self, status: dict[str, Any], meta: Callable[[], dict[str, Any]] | None = None) -> list[Message]:
        """``meta``: gives the run's run.json as far as it is written (its rig, wheel and source), read
        only when a word goes. Never raises: it may run in the test's own thread (`rig-daq run`)."""
        try:
            return [m for m in (self._limit(status, meta), self._disk(status, meta)) if m is not None]
        except Exception as exc:
            log.warning("warning not queued: %s", exc)
            return []

    def _once(self, status: dict[str, Any], event: str) -> bool:
        run_id = status.get("run_id")
        if not self.config.notify.targets or not run_id or (run_id, event) in self.warned:
            return False
        self.warned.add((run_id, event))
        return True

    def _fields(self, event: str, status: dict[str, Any], meta: dict[str, Any]) -> dict[str, Any]:
        run_id = status["run_id"]
        return {"event": event, "rig": meta.get("rig") or self.config.rig.resolved, "run_id": run_id,
                "wheel": meta.get("wheel"), "test_t_s": status.get("t_s"),
                "utc": datetime.now(UTC).isoformat(timespec="seconds"), "link": _link(self.config, run_id),
                "source": meta.get("source")}

    def _put(self, event: str, text: str, fields: dict[str, Any]) -> Message | None:
        text += f"\n{fields['link']}" if fields["link"] else ""
        return outbox_of(self.data_dir, self.config).put(event, text, fields, self.config.notify.targets)

    def _limit(self, status: dict[str, Any], run: Callable[[], dict[str, Any]] | None) -> Message | None:
        p = status.get("prediction")
        if not p or p.get("limit") is None or p["limit_in_s"] > self.config.notify.warn_before_min * 60 \
                or not self._once(status, "limit predicted"):
            return None
        fields = self._fields("limit predicted", status, run() if run is not None else {})
        fields |= {"braking_power_w": p.get("braking_power_w"), "limit": p["limit"], "limit_c": p["limit_c"],
                   "limit_in_s": p["limit_in_s"]}
        return self._put("limit predicted", f"rig {fields['rig']}: test {fields['run_id']}: the model expects the "
                         f"{p['limit']} limit ({p['limit_c']:g} °C) in about {p['limit_in_s'] / 60:.0f} min (a model "
                         "estimate, not a safety function: the limit stops the test whatever it says)", fields)

    def _disk(self, status: dict[str, Any], run: Callable[[], dict[str, Any]] | None) -> Message | None:
        low = status.get("disk_low")
        if not low or not self._once(status, "disk low"):
            return None
        fields = self._fields("disk low", status, run() if run is not None else {}) | {
            k: low[k] for k in ("free_mb", "needed_mb", "fills_in_s", "left_s")}
        return self._put("disk low", f"rig {fields['rig']}: test {fields['run_id']}: the data disk is low "
                         f"({low['free_mb']:.1f} MB free; the rest of the test needs about {low['needed_mb']:.1f} MB): "
                         f"it fills in about {low['fills_in_s'] / 60:.0f} min and the test then stops; make room",
                         fields)


def tell_ended(data_dir: Path, config: RigConfig, meta: RunMeta) -> Message | None:
    """The word that a test ended (completed, aborted with its reason, interrupted), into the outbox;
    None without targets. Fields: event, rig, run id, wheel, power, outcome, reason, UTC, the run
    page's link (`[service] public_url`); never a token."""
    rig = meta.rig or config.rig.resolved
    fields: dict[str, Any] = {
        "event": "test ended", "rig": rig, "run_id": meta.id, "wheel": meta.wheel,
        "braking_power_w": meta.setpoints.braking_power_w, "outcome": meta.outcome, "reason": meta.abort_reason,
        "aborted_by": meta.aborted_by.label if meta.aborted_by else None, "utc": meta.ended_utc,
        "link": _link(config, meta.id), "source": meta.source}
    text = ended_words(meta, rig) + (f"\n{fields['link']}" if fields["link"] else "")
    return outbox_of(data_dir, config).put("test ended", text, fields, config.notify.targets)


def tell_plan_done(data_dir: Path, config: RigConfig, plan: Plan, text: str) -> Message | None:
    """The word that a plan's last cell is done, with its fit's outcome (``text``: in words)."""
    done = plan.done or {}
    fields: dict[str, Any] = {
        "event": "plan done", "rig": plan.rig or config.rig.resolved, "plan": plan.name,
        "runs": done.get("runs", []), "outcome": done.get("outcome"), "rmse_pct": done.get("rmse_pct"),
        "reason": done.get("reason"), "utc": done.get("utc"),
        "link": _link(config, plan.name, "plan")}
    text = text + (f"\n{fields['link']}" if fields["link"] else "")
    return outbox_of(data_dir, config).put("plan done", text, fields, config.notify.targets)
