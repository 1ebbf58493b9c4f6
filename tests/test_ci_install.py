""".ci/run's apt runs beside the suite: a test that needs what it installs waits for its exit code and
fails with apt's words when it failed (tests/conftest.py ci_installed)."""

import threading

import pytest

from tests.conftest import CI_INSTALL, ci_installed


def test_a_test_waits_for_apt_to_end(tmp_path, monkeypatch):
    done = tmp_path / "done"
    monkeypatch.setenv(CI_INSTALL, str(done))
    ended = threading.Timer(0.3, done.write_text, args=("0\n",))
    ended.start()
    ci_installed(timeout_s=30)
    assert done.read_text() == "0\n"   # it returned once apt had said so, not before


def test_a_failed_apt_fails_the_test_with_its_words(tmp_path, monkeypatch):
    (tmp_path / "log").write_text("E: Unable to locate package chromium\n")
    (tmp_path / "done").write_text("100\n")
    monkeypatch.setenv(CI_INSTALL, str(tmp_path / "done"))
    with pytest.raises(pytest.fail.Exception, match=r"apt-get failed \(100\):\nE: Unable to locate package"):
        ci_installed(timeout_s=30)


def test_an_apt_that_never_ends_is_said(tmp_path, monkeypatch):
    monkeypatch.setenv(CI_INSTALL, str(tmp_path / "done"))
    with pytest.raises(AssertionError, match="did not end within 0.5 s"):
        ci_installed(timeout_s=0.5)
