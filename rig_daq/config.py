"""rig.toml, the whole of it: the wires' sections (each driver's, `drivers.config`) and the
application's own — the protocol with its safety settings, and the service.

Every numeric setting has a range and every choice its set; a bad value is refused with
`[section].key`, the value and what is allowed (exit 2), before anything connects. The safety
settings have hard bounds: the brake and tyre limits may be lowered, never raised above the
protocol's (spec §2: 300 °C, 80 °C) unless `[protocol] limits_override_reason` says why, and then
the reason is logged in every run; the braking power is capped at the rig's 4 kW.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import re
import socket
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

from drivers.config import ConfigError, WireConfig, build_document, load_toml, positive, setting
from drivers.settings import texts

# spec §2: the test is stopped above these; braking power was limited to 4 kW for safety
PROTOCOL_BRAKE_LIMIT_C = 300.0
PROTOCOL_TYRE_LIMIT_C = 80.0
RIG_MAX_BRAKING_POWER_W = 4000.0
# however good the reason, a limit is never raised past these: brake fade and rubber fatigue (spec §5)
BRAKE_LIMIT_CEILING_C = 400.0
TYRE_LIMIT_CEILING_C = 120.0
ANSWER_COPIES = 16     # a query's memory over its answer's bound (512 MB over 32 MB held; 256 MB crashed its worker)
RIG_OPEN_TIMEOUT_S = 60.0   # a start (POST /runs) waits this long for the rig to open; the client waits longer
MIN_TOKEN_CHARS = 16   # a service token shorter than this is guessed in hours at the sign-in's pace


def check_token(token: str | None, where: str) -> None:
    """A service token long enough not to be guessed (ConfigError naming ``where``)."""
    if token is not None and len(token) < MIN_TOKEN_CHARS:
        raise ConfigError(f"{where} is {len(token)} characters: a service token must be at least "
                          f"{MIN_TOKEN_CHARS} (rig-daq users add makes named ones)")


def check_http_url(url: str, where: str) -> None:
    """ConfigError naming ``where`` unless ``url`` is http:// or https:// and a host."""
    if not re.match(r"^https?://[^\s/]+", url):
        raise ConfigError(f"{where}: {url!r} must start http:// or https:// and a host")


@dataclass(frozen=True)
class ProtocolConfig:
    """The alpine-braking protocol (spec §2), its abort limits, tolerances and the safe stop's thresholds."""

    brake_limit_c: float = setting(PROTOCOL_BRAKE_LIMIT_C, 0.0, BRAKE_LIMIT_CEILING_C, "°C", low_open=True)
    tyre_limit_c: float = setting(PROTOCOL_TYRE_LIMIT_C, 0.0, TYRE_LIMIT_CEILING_C, "°C", low_open=True)
    limits_override_reason: str = ""         # required to raise a limit above the protocol's; logged in every run
    speed_kmh: float = positive(20.0, "km/h", 25.0)
    axle_force_n: float = positive(20000.0, "N", 25000.0)
    free_roll_h: float = positive(4.0, "h", 48.0)
    braking_h: float = positive(4.0, "h", 48.0)
    max_braking_power_w: float = positive(RIG_MAX_BRAKING_POWER_W, "W", RIG_MAX_BRAKING_POWER_W)
    load_tolerance_pct: float = positive(2.0, "%", 50.0)   # to reach before going on
    load_fault_pct: float = positive(5.0, "%", 50.0)       # sustained deviation that aborts
    load_fault_s: float = positive(10.0, "s", 600.0)
    speed_tolerance_kmh: float = positive(0.5, "km/h", 5.0)
    settle_s: float = positive(5.0, "s", 600.0)          # a target must hold this long to count as reached
    reach_timeout_s: float = positive(180.0, "s", 3600.0)
    free_roll_average_min: float = positive(10.0, "min", 240.0)   # free-roll power = mean of this last stretch
    plc_lost_abort_s: float = positive(5.0, "s", 60.0)
    plc_frozen_s: float = positive(3.0, "s", 60.0)       # DB12's scan counter unchanged this long: PLC not running
    loadcell_silent_s: float = positive(10.0, "s", 600.0)
    camera_silent_intervals: float = positive(2.0, "intervals", 20.0)
    ppr_saturated_abort_s: float = positive(30.0, "s", 600.0)
    thermocouple_source: str = setting("can", choices=("can", "ni"))
    # the safe stop: each step confirmed on DB12 below its threshold within its time
    released_pressure_bar: float = positive(0.1, "bar", 1.0)      # brake released
    stopped_speed_kmh: float = positive(0.5, "km/h", 5.0)         # wheel stopped (and, at the checks, not moving)
    unloaded_force_n: float = positive(500.0, "N", 5000.0)        # axle unloaded
    release_timeout_s: float = positive(15.0, "s", 600.0)
    stop_timeout_s: float = positive(120.0, "s", 600.0)
    unload_timeout_s: float = positive(120.0, "s", 600.0)
    # the start-up checks
    checks_thermocouple_s: float = positive(2.0, "s", 60.0)       # samples looked at before judging them
    checks_camera_margin_s: float = positive(5.0, "s", 600.0)     # beyond camera_silent_intervals for a first export
    # every thermocouple this close to the ambient (the cold junction) at the start, as the model and the
    # fit assume; not below 2 °C: two J-type junctions (±2.2 °C) may disagree by that on a cold wheel
    start_within_c: float = setting(5.0, 2.0, 50.0, "°C")

    def check(self, where: str) -> None:
        """Rules across keys: a raised limit needs its reason; the fault band lies beyond the reach band."""
        for key, value, protocol in (("brake_limit_c", self.brake_limit_c, PROTOCOL_BRAKE_LIMIT_C),
                                     ("tyre_limit_c", self.tyre_limit_c, PROTOCOL_TYRE_LIMIT_C)):
            if value > protocol and not self.limits_override_reason.strip():
                raise ConfigError(f"[{where}].{key} = {value:g} °C is above the protocol's {protocol:g} °C: "
                                  f"lower it, or say why in [{where}].limits_override_reason (logged in every run)")
        if self.load_fault_pct <= self.load_tolerance_pct:
            raise ConfigError(f"[{where}].load_fault_pct = {self.load_fault_pct:g} %: must be above "
                              f"load_tolerance_pct ({self.load_tolerance_pct:g} %), or reaching the load would trip")

    @property
    def raised_limits(self) -> bool:
        return self.brake_limit_c > PROTOCOL_BRAKE_LIMIT_C or self.tyre_limit_c > PROTOCOL_TYRE_LIMIT_C


@dataclass(frozen=True)
class ServiceConfig:
    """`rig-daq serve`: where runs go and how clients prove who they are."""

    data_dir: str = "runs"
    host: str = "127.0.0.1"
    port: int = setting(8000, 1, 65535)
    token: str | None = None                 # RIG_DAQ_TOKEN in the environment wins: an admin
    users_file: str | None = None            # named users (rig-daq users); default users.json beside data_dir
    tls_cert: str | None = None              # PEM certificate (chain) and its key: HTTPS through uvicorn
    tls_key: str | None = None
    # the reverse proxies in front (addresses or networks, comma-separated) whose X-Forwarded-For is
    # believed; none by default: the socket's peer is who called (sign-in lockout, audit.jsonl)
    trusted_proxies: str = ""
    public_url: str = ""                     # the dashboard as the lab reaches it: the links in notifications

    def check(self, where: str) -> None:
        check_token(self.token, f"[{where}].token")
        if self.public_url:
            check_http_url(self.public_url, f"[{where}].public_url")
        for entry in self.proxies:
            try:
                ipaddress.ip_network(entry, strict=False)
            except ValueError:
                raise ConfigError(f"[{where}].trusted_proxies: {entry!r} is not an IP address or network") from None

    @property
    def proxies(self) -> list[str]:
        return [p.strip() for p in self.trusted_proxies.split(",") if p.strip()]

    def users_path(self, data_dir: str | Path | None = None) -> Path:
        """The users file: users_file, else users.json beside the data folder (``data_dir`` or data_dir's)."""
        if self.users_file:
            return Path(self.users_file)
        return Path(data_dir if data_dir is not None else self.data_dir).resolve().parent / "users.json"


RIG_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,39}$")


def default_rig_name() -> str:
    """This machine's host name, as far as it makes a rig name (letters, digits, _ . -)."""
    name = re.sub(r"[^A-Za-z0-9_.-]", "-", socket.gethostname().split(".")[0]).strip("-_.")[:40]
    return name or "rig"


def check_rig_name(name: str, where: str = "[rig].name") -> str:
    if not RIG_NAME.match(name):
        raise ConfigError(f"{where} = {name!r}: must be 1–40 letters, digits, '_', '.' or '-', starting with a "
                          "letter or digit (it names the rig's folder in the store and is part of each run id)")
    return name


REFERENCE_MAX_CHARS = 100   # a calibration certificate's reference, the lab's name


@dataclass(frozen=True)
class RigSection:
    """Which rig this is: its name goes into every run id and run.json, and its folder in the store."""

    name: str = ""                           # "" : this machine's host name
    lab: str = ""                            # the laboratory, as its test reports name it

    def check(self, where: str) -> None:
        if self.name:
            check_rig_name(self.name, f"[{where}].name")
        if len(self.lab) > REFERENCE_MAX_CHARS or "\n" in self.lab:
            raise ConfigError(f"[{where}].lab must be one line of at most {REFERENCE_MAX_CHARS} characters")

    @property
    def resolved(self) -> str:
        return self.name or default_rig_name()


@dataclass(frozen=True)
class StoreConfig:
    """The lab's shared store of every rig's tests (a folder or network share); finished runs are published there."""

    root: str = ""                           # "" : none (the data folder is still queryable as a store)
    # what one catalog query of the service's users may take (rig_daq.store.query_pool): the rig PC keeps the rest
    query_memory_mb: int = setting(512, 256, 8192, "MB")    # memory, beyond the query worker's own libraries
    query_threads: int = setting(1, 1, 8)                   # DuckDB's threads for one query
    query_timeout_s: float = setting(30.0, 1.0, 600.0, "s")
    query_answer_mb: float = setting(32.0, 1.0, 512.0, "MB")  # an answer's size as JSON, at most
    query_workers: int = setting(2, 1, 8)                   # queries at once, in all (each in a process of its own)
    queries_per_user: int = setting(2, 1, 8)                # at once, per signed-in user

    def check(self, where: str) -> None:
        if self.query_memory_mb < ANSWER_COPIES * self.query_answer_mb:
            raise ConfigError(f"[{where}].query_memory_mb = {self.query_memory_mb} MB: must be at least "
                              f"{ANSWER_COPIES} × query_answer_mb ({ANSWER_COPIES * self.query_answer_mb:g} MB): an "
                              "answer is held several times over while it is made")

    @property
    def path(self) -> Path | None:
        return Path(self.root) if self.root else None


@dataclass(frozen=True)
class SmtpConfig:
    """The lab's mail server, for `[notify] email` (rig_daq.notify)."""

    host: str = ""
    port: int = setting(587, 1, 65535)
    security: str = setting("starttls", choices=("starttls", "tls", "none"))   # none: loopback relays only
    user: str = ""                           # "" : no login
    password_file: str = ""                  # the password, alone in a file only the service may read
    from_: str = ""                          # rig.toml's `from`: the sender's address
    timeout_s: float = setting(10.0, 1.0, 120.0, "s")

    def check(self, where: str) -> None:
        if self.user and not self.password_file:
            raise ConfigError(f"[{where}].user = {self.user!r} needs password_file (the password is never in rig.toml)")


@dataclass(frozen=True)
class NotifyConfig:
    """Word to the technician when a test ends (rig_daq.notify): e-mail and chat webhooks, sent from
    an outbox on disk so that no sample and no safe stop waits for a server."""

    email: tuple[str, ...] = texts()
    webhooks: tuple[str, ...] = texts()
    warn_before_min: float = setting(30.0, 1.0, 600.0, "min")   # the model expects a limit this soon: say so
    retry_max_s: float = setting(3600.0, 10.0, 86400.0, "s")   # the longest wait between two tries of a message
    smtp: SmtpConfig = SmtpConfig()

    def check(self, where: str) -> None:
        for address in self.email:
            if not re.match(r"^[^@\s]+@[^@\s]+$", address):
                raise ConfigError(f"[{where}].email: {address!r} is not an e-mail address")
        for url in self.webhooks:
            check_http_url(url, f"[{where}].webhooks")
        if self.email and not (self.smtp.host and self.smtp.from_):
            raise ConfigError(f"[{where}].email needs [{where}.smtp] host and from")

    @property
    def targets(self) -> tuple[str, ...]:
        """Where each message goes: mailto:ADDRESS and the webhooks' URLs."""
        return tuple(f"mailto:{a}" for a in self.email) + self.webhooks


CALIBRATED = ("shoe", "beam", "bolt", "camera", "loadcell")   # the instruments [calibration] may describe


@dataclass(frozen=True)
class Calibration:
    """One instrument's calibration: the certificate's reference and the date the next one is due."""

    reference: str = ""   # "": none recorded
    due: str = ""         # YYYY-MM-DD

    def check(self, where: str) -> None:
        if len(self.reference) > REFERENCE_MAX_CHARS:
            raise ConfigError(f"[{where}].reference must be at most {REFERENCE_MAX_CHARS} characters")
        if self.due:
            try:
                due = date.fromisoformat(self.due)
            except ValueError:
                raise ConfigError(f"[{where}].due = {self.due!r}: a date as YYYY-MM-DD") from None
            if not 2000 <= due.year <= 2100:
                raise ConfigError(f"[{where}].due = {self.due!r}: must be within 2000–2100")
        if bool(self.due) != bool(self.reference):
            raise ConfigError(f"[{where}] needs both reference and due (the certificate and the next calibration)")

    def days_left(self, today: date) -> int | None:
        return None if not self.due else (date.fromisoformat(self.due) - today).days


@dataclass(frozen=True)
class CalibrationConfig:
    """[calibration.<instrument>] reference and due, for the thermocouples (shoe, beam, bolt), the
    camera and the load cell: kept in each run's run.json, listed in its report; `rig-daq check` and
    the start of a test warn when one is due within `warn_days` or past it."""

    shoe: Calibration = Calibration()
    beam: Calibration = Calibration()
    bolt: Calibration = Calibration()
    camera: Calibration = Calibration()
    loadcell: Calibration = Calibration()
    warn_days: int = setting(30, 0, 365, "days")

    def recorded(self) -> dict[str, dict[str, str]]:
        """run.json's calibration: each instrument that has a record."""
        return {name: {"reference": c.reference, "due": c.due} for name in CALIBRATED
                if (c := getattr(self, name)).reference}

    def due(self, today: date) -> list[str]:
        """Each instrument due within warn_days or past it, in words."""
        out = []
        for name in CALIBRATED:
            c: Calibration = getattr(self, name)
            left = c.days_left(today)
            if left is None or left > self.warn_days:
                continue
            what = f"the {name}{' thermocouple' if name in ('shoe', 'beam', 'bolt') else ''}'s calibration " \
                   f"{c.reference}"
            out.append(f"{what} was due {c.due}, {-left} days ago: recalibrate it" if left < 0 else
                       f"{what} is due {c.due}, in {left} days")
        return out


@dataclass(frozen=True)
class RigConfig(WireConfig):
    """rig.toml: the wires (drivers.config) and the application's sections."""

    rig: RigSection = RigSection()
    protocol: ProtocolConfig = ProtocolConfig()
    service: ServiceConfig = ServiceConfig()
    store: StoreConfig = StoreConfig()
    notify: NotifyConfig = NotifyConfig()
    calibration: CalibrationConfig = CalibrationConfig()


def with_rig(config: RigConfig, name: str | None) -> RigConfig:
    """``config`` with the rig named ``name`` (--rig), checked; unchanged for None."""
    if name is None:
        return config
    return dataclasses.replace(config, rig=dataclasses.replace(config.rig, name=check_rig_name(name, "--rig")))


def with_store(config: RigConfig, root: Path | None) -> RigConfig:
    """``config`` publishing to ``root`` (--store); unchanged for None."""
    if root is None:
        return config
    return dataclasses.replace(config, store=dataclasses.replace(config.store, root=str(root)))


def parse_config(raw: dict[str, Any]) -> RigConfig:
    """A RigConfig from a parsed TOML document; ConfigError names [section].key."""
    return build_document(RigConfig, raw)


def load_config(path: str | Path) -> RigConfig:
    """Read rig.toml; a missing file or a bad key is a ConfigError naming it."""
    return load_toml(path, "config file", parse_config)
