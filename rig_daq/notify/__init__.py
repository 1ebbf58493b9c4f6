"""Word to the technician (`[notify]` in rig.toml): a message when a test ends, written to the data
folder's outbox (rig_daq.notify.outbox) and sent from there by e-mail and to chat webhooks
(rig_daq.notify.sender), never from the test's own thread."""

from __future__ import annotations

from pathlib import Path
from typing import Any
from urllib.parse import quote

from rig_daq.config import RigConfig
from rig_daq.schema import RunMeta

from .outbox import Message, Outbox

__all__ = ["Message", "Outbox", "outbox_of", "tell_ended"]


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


def tell_ended(data_dir: Path, config: RigConfig, meta: RunMeta) -> Message | None:
    """The word that a test ended (completed, aborted with its reason, interrupted), into the outbox;
    None without targets. Fields: event, rig, run id, wheel, power, outcome, reason, UTC, the run
    page's link (`[service] public_url`); never a token."""
    rig = meta.rig or config.rig.resolved
    public = config.service.public_url.rstrip("/")
    fields: dict[str, Any] = {
        "event": "test ended", "rig": rig, "run_id": meta.id, "wheel": meta.wheel,
        "braking_power_w": meta.setpoints.braking_power_w, "outcome": meta.outcome, "reason": meta.abort_reason,
        "aborted_by": meta.aborted_by.label if meta.aborted_by else None, "utc": meta.ended_utc,
        "link": f"{public}/#run={quote(meta.id)}" if public else None, "source": meta.source}
    text = ended_words(meta, rig) + (f"\n{fields['link']}" if fields["link"] else "")
    return outbox_of(data_dir, config).put("test ended", text, fields, config.notify.targets)
