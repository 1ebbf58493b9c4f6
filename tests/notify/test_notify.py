"""Word to the technician: a test that ends sends one mail (to a real SMTP server on loopback,
aiosmtpd) and one webhook (to a real HTTP receiver) with its outcome and reason; a slow or dead
server delays no sample and no safe stop; what it missed waits in the outbox and goes, across a
restart of the service, once the server is back. `rig-daq notify test` says what each answered."""

import csv
import email
import email.policy
import json
import time
import tomllib

import pandas as pd
import pytest
from aiosmtpd.controller import Controller

from rig_daq.config import parse_config
from rig_daq.notify import outbox_of
from rig_daq.protocol import TestRequest
from rig_daq.service.manager import RunManager
from tests.conftest import free_port

from .conftest import Hooks, Inbox

SHORT = TestRequest("dual-steel", 2500, 0.01, 0.05)      # a drill 1 min into braking stops it
DRILL = ["e-stop@braking+1m"]
PUBLIC = "https://rig-7.lab.example:8000"


def rig_toml(smtp_port, hook_port, timeout_s=2, smtp_login=""):
    """rig.toml's text: the lab's mail server and (``hook_port`` not None) a chat webhook, both on
    loopback; ``smtp_login``: the server's user and password_file lines."""
    hooks = f'["http://127.0.0.1:{hook_port}/hook"]' if hook_port is not None else "[]"
    return f"""
[service]
public_url = "{PUBLIC}/"
[notify]
email = ["technician@lab.example"]
webhooks = {hooks}
[notify.smtp]
host = "127.0.0.1"
port = {smtp_port}
security = "none"
from = "rig-7@lab.example"
timeout_s = {timeout_s}
{smtp_login}"""


def config_for(smtp_port, hook_port, timeout_s=2):
    return parse_config(tomllib.loads(rig_toml(smtp_port, hook_port, timeout_s)))


def until(condition, timeout_s=30.0, what="the condition"):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} within {timeout_s:g} s"
        time.sleep(0.05)


def run_one(config, data_dir):
    """A test on the service's simulator, stopped by a drill; its run.json."""
    manager = RunManager(config, data_dir, sim=True, speed=None)
    try:
        meta = manager.start(SHORT, DRILL)
        manager.wait(120)
        return json.loads((data_dir / meta["id"] / "run.json").read_text()), manager
    except BaseException:
        manager.close()
        raise


def after_the_drill(events):
    """The abort and the safe stop's steps, each at its seconds after the drill fired."""
    drilled = events.loc[events["kind"] == "drill", "t_s"].iloc[0]
    stop = events[(events["t_s"] >= drilled) & (events["message"].str.startswith(("safe stop", "abort"))
                                                 | (events["kind"] == "phase"))]
    return pd.DataFrame({"message": stop["message"].to_numpy(), "after_s": (stop["t_s"] - drilled).to_numpy()})


def log_rows(data_dir):
    with (data_dir / ".notify" / "log.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.fixture
def servers():
    inbox, smtp_port, hook_port = Inbox(), free_port(), free_port()
    mail = Controller(inbox, hostname="127.0.0.1", port=smtp_port)
    mail.start()
    hooks = Hooks(hook_port)
    yield inbox, hooks, smtp_port, hook_port
    mail.stop()
    hooks.close()


@pytest.mark.waits   # servers that answer late or not at all: ~10 s of real time, little CPU
def test_slow_and_dead_servers_delay_nothing_and_get_the_word_after_a_restart(tmp_path, cli):
    """The same test with no one to tell, and with a webhook 10 s per reply and no mail server: the
    same samples at the same stamps and the same safe stop; the word waits in the outbox (`rig-daq
    notify send` says so while the servers are down), and a restarted service sends it once both answer."""
    smtp_port, hook_port = free_port(), free_port()
    quiet, manager = run_one(parse_config({}), tmp_path / "quiet")
    manager.close()
    hooks = Hooks(hook_port, delay_s=10.0)
    try:
        loud, manager = run_one(config_for(smtp_port, hook_port), tmp_path / "runs")
        until(lambda: log_rows_or_none(tmp_path / "runs"), what="the first try in log.csv")
        manager.close()
        # The service's simulator takes a command up to its lead (0.8 s) late, as over a network, so a phase
        # of two like runs may start a second apart (seen under load: the free roll at 42.1 s and 43.1 s).
        # So: every sample on time in both, and the same safe stop after the drill, to within that second.
        folders = [tmp_path / "quiet" / quiet["id"], tmp_path / "runs" / loud["id"]]
        for name, period_s in (("thermocouples.csv", 0.1), ("plc.csv", 1.0)):
            for folder in folders:
                t = pd.read_csv(folder / name)["t_s"]
                assert t.iloc[0] <= period_s + 1e-6 and t.diff().max() < period_s + 0.01, (name, folder.parent.name)
        stops = [after_the_drill(pd.read_csv(folder / "events.csv")) for folder in folders]
        assert stops[0]["message"].tolist() == stops[1]["message"].tolist()
        assert "safe stop: axle unloaded" in stops[1]["message"].tolist() and len(stops[1]) >= 5
        assert (stops[0]["after_s"] - stops[1]["after_s"]).abs().max() <= 1.0, stops
        assert abs(loud["abort_t_s"] - quiet["abort_t_s"]) <= 1.0
        rows = log_rows(tmp_path / "runs")
        assert {r["outcome"] for r in rows} == {"failed"} and {r["target"] for r in rows} == {
            f"http://127.0.0.1:{hook_port}/hook", "mailto:technician@lab.example"}
        [waiting] = outbox_of(tmp_path / "runs", parse_config({})).messages()
        assert waiting.fields["run_id"] == loud["id"] and len(waiting.pending) == 2
        config = tmp_path / "rig.toml"
        config.write_text(rig_toml(smtp_port, hook_port))
        still = cli("notify", "send", "--config", config, "--data-dir", tmp_path / "runs")   # the servers still down
        assert still.returncode == 1 and "1 message(s) tried; 1 still to send" in still.stdout
        assert waiting.id in still.stderr and len(log_rows(tmp_path / "runs")) == 4

        hooks.delay_s = 0.0                                     # the servers are back; the service starts again
        inbox = Inbox()
        mail = Controller(inbox, hostname="127.0.0.1", port=smtp_port)
        mail.start()
        try:
            again = RunManager(config_for(smtp_port, hook_port), tmp_path / "runs", sim=True)
            try:
                until(lambda: inbox.mails and hooks.bodies and not again.outbox.messages(), what="the word sent")
            finally:
                again.close()
        finally:
            mail.stop()
        sent = email.message_from_bytes(inbox.mails[0].content, policy=email.policy.default).get_content()
        assert hooks.bodies[0]["run_id"] == loud["id"] and loud["id"] in sent
    finally:
        hooks.close()


def log_rows_or_none(data_dir):
    path = data_dir / ".notify" / "log.csv"
    return log_rows(data_dir) if path.exists() and len(log_rows(data_dir)) >= 2 else None


def test_notify_test_says_what_each_server_answered(servers, tmp_path, cli):
    inbox, hooks, smtp_port, hook_port = servers
    config = tmp_path / "rig.toml"
    config.write_text(rig_toml(smtp_port, hook_port))
    ok = cli("notify", "test", "--config", config)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.count("sent") == 2 and len(inbox.mails) == 1 and hooks.bodies[0]["event"] == "test"
    hooks.status = 500
    refused = cli("notify", "test", "--config", config)
    assert refused.returncode == 1 and "failed: HTTP 500" in refused.stdout


@pytest.mark.parametrize("text, words", [
    ('[notify]\nemail = ["nobody"]\n[notify.smtp]\nhost = "h"\nfrom = "a@b"\n', "'nobody' is not an e-mail address"),
    ('[notify]\nemail = ["a@b.c"]\n', "[notify].email needs [notify.smtp] host and from"),
    ('[notify]\nwebhooks = ["ftp://x"]\n', "must start http:// or https://"),
    ('[notify.smtp]\nsecurity = "ssl"\n', "[notify.smtp].security = 'ssl': must be one of starttls, tls, none"),
    ('[notify.smtp]\nuser = "rig"\n', "needs password_file"),
    ('[notify]\nretry_max_s = 1\n', "[notify].retry_max_s = 1 s: must be [10, 86400] s"),
])
def test_bad_notify_settings_are_refused_by_key(text, words):
    from drivers.config import ConfigError

    with pytest.raises(ConfigError, match=None) as info:
        parse_config(tomllib.loads(text))
    assert words in str(info.value)


def test_a_test_stopped_by_a_limit_sends_the_models_warning_then_its_end_with_the_reason(servers, tmp_path):
    """A lowered brake limit the model sees coming within `warn_before_min`: one warning while braking,
    before the trip; then one mail and one webhook of the test's end, with its reason and link."""
    inbox, hooks, smtp_port, hook_port = servers
    manager = RunManager(config_for(smtp_port, hook_port), tmp_path / "runs", sim=True, speed=None)
    try:
        meta = manager.start(TestRequest("dual-steel", 4000, 0.01, 1.0, brake_limit_c=90.0))
        manager.wait(120)
        until(lambda: len(hooks.bodies) == 2 and len(inbox.mails) == 2 and not manager.outbox.messages(),
              what="two webhooks, two mails and an empty outbox")
    finally:
        manager.close()
    run = json.loads((tmp_path / "runs" / meta["id"] / "run.json").read_text())
    assert run["outcome"] == "aborted" and run["abort_reason"].startswith("brake temperature")
    warning, ended = hooks.bodies
    assert warning["event"] == "limit predicted" and warning["run_id"] == meta["id"] and warning["limit"] == "brake"
    assert warning["limit_c"] == 90.0 and 0 < warning["limit_in_s"] <= 30 * 60
    assert warning["test_t_s"] < run["abort_t_s"] and "not a safety function" in warning["text"]
    assert ended["event"] == "test ended" and ended["run_id"] == meta["id"] and ended["outcome"] == "aborted"
    assert ended["reason"] == run["abort_reason"] and ended["wheel"] == "dual-steel"
    assert ended["braking_power_w"] == 4000 and ended["utc"] == run["ended_utc"]
    assert ended["link"] == f"{PUBLIC}/#run={meta['id']}" and ended["link"] in ended["text"]
    assert "token" not in json.dumps(hooks.bodies).lower()
    mails = [email.message_from_bytes(m.content, policy=email.policy.default) for m in inbox.mails]
    assert all(m.rcpt_tos == ["technician@lab.example"] and m.mail_from == "rig-7@lab.example" for m in inbox.mails)
    assert "expects the brake limit" in mails[0]["Subject"] and "aborted" in mails[1]["Subject"]
    body = mails[1].get_content()
    assert f"test {meta['id']} aborted" in body and run["abort_reason"] in body
    rows = log_rows(tmp_path / "runs")
    assert sorted((r["event"], r["target"], r["outcome"]) for r in rows) == sorted(
        (event, target, "sent") for event in ("limit predicted", "test ended")
        for target in (f"http://127.0.0.1:{hook_port}/hook", "mailto:technician@lab.example"))
    assert {r["run_id"] for r in rows} == {meta["id"]}


def test_the_log_is_never_written_through_a_link(tmp_path):
    """The outbox's log.csv, a link to a lab's file: the try fails, the lab's file is as it was."""
    outbox = outbox_of(tmp_path, parse_config({}))
    message = outbox.put("test ended", "words", {"run_id": "r1"}, ("mailto:technician@lab.example",))
    lab_file = tmp_path / "lab-notes.csv"
    lab_file.write_text("the lab's own\n")
    outbox.log_path.symlink_to(lab_file)
    with pytest.raises(OSError):
        outbox.tried(message, {"mailto:technician@lab.example": None})
    assert lab_file.read_text() == "the lab's own\n" and outbox.log_path.is_symlink()


def test_the_smtp_login_takes_its_password_from_a_file_only_the_owner_reads(tmp_path, cli):
    from aiosmtpd.smtp import AuthResult

    def authenticate(server, session, envelope, mechanism, auth_data):
        return AuthResult(success=(auth_data.login, auth_data.password) == (b"rig-7", b"s3cret"))

    inbox, port = Inbox(), free_port()
    mail = Controller(inbox, hostname="127.0.0.1", port=port, authenticator=authenticate, auth_require_tls=False)
    mail.start()
    try:
        secret = tmp_path / "smtp-password"
        secret.write_text("s3cret\n")
        secret.chmod(0o600)
        config = tmp_path / "rig.toml"
        config.write_text(rig_toml(port, None, smtp_login=f'user = "rig-7"\npassword_file = "{secret}"\n'))
        assert cli("notify", "test", "--config", config).returncode == 0 and len(inbox.mails) == 1
        secret.chmod(0o644)
        readable = cli("notify", "test", "--config", config)
        assert readable.returncode == 1 and f"chmod 600 {secret}" in readable.stdout and "s3cret" not in readable.stdout
        secret.chmod(0o600)
        secret.write_text("wrong\n")
        assert cli("notify", "test", "--config", config).returncode == 1 and len(inbox.mails) == 1
    finally:
        mail.stop()
