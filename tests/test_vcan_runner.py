"""The vcan runner's judgement and plumbing (tools/vcan/runner.py), without booting qemu.

The guest run itself is exercised by `./blindgrasp test-vcan` (docs/vcan.md); these check the parts
that decide pass or fail and what goes into the guest, which must hold whatever the guest does.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

from vcan import runner  # noqa: E402

JUNIT = """<?xml version="1.0" encoding="utf-8"?>
<testsuites><testsuite name="pytest" errors="{errors}" failures="{failures}" skipped="{skipped}"
 tests="{tests}" time="1.0"></testsuite></testsuites>
"""


def _share(tmp_path: Path, rc: str | None = None, tests: int = 0, failures: int = 0, errors: int = 0) -> Path:
    if rc is not None:
        (tmp_path / "rc").write_text(rc + "\n")
    if tests:
        (tmp_path / "junit.xml").write_text(JUNIT.format(tests=tests, failures=failures, errors=errors, skipped=0))
    return tmp_path


def test_read_junit_counts_errors_as_failures(tmp_path):
    (tmp_path / "r.xml").write_text(JUNIT.format(tests=10, failures=2, errors=1, skipped=3))
    counts = runner.read_junit(tmp_path / "r.xml")
    assert counts == runner.Counts(passed=4, failed=3, skipped=3)
    assert counts.line() == "4 passed, 3 failed, 3 skipped"
    assert runner.read_junit(tmp_path / "missing.xml") is None
    (tmp_path / "bad.xml").write_text("<testsuites")
    assert runner.read_junit(tmp_path / "bad.xml") is None


def test_a_guest_that_wrote_nothing_is_a_failure(tmp_path):
    code, counts, why = runner.judge(_share(tmp_path))
    assert code == 1
    assert counts.failed == 1
    assert "no result" in why


def test_a_junit_report_without_the_exit_code_is_still_a_failure(tmp_path):
    # The tests may have run, but the guest died before saying how they ended.
    code, counts, _ = runner.judge(_share(tmp_path, rc=None, tests=5))
    assert code == 1
    assert counts.failed >= 1


@pytest.mark.parametrize(
    ("guest", "expected_code", "phrase"),
    [
        (("0", 6, 0), 0, "passed"),
        (("1", 6, 2), 1, "exited 1"),
        (("5", 0, 0), 1, "collected no"),
        (("0", 0, 0), 1, "no test passed"),
        (("garbage", 6, 0), 1, "unreadable"),
        (("2", 0, 0), 2, "exited 2"),  # interrupted or usage error: not a pass, even with no failures
    ],
)
def test_the_verdict_follows_the_guest_exit_code_and_counts(tmp_path, guest, expected_code, phrase):
    rc, tests, failures = guest
    code, counts, why = runner.judge(_share(tmp_path, rc=rc, tests=tests, failures=failures))
    assert code == expected_code
    assert phrase in why
    if expected_code:
        assert counts.failed >= 1, "a failing verdict must not print a clean '0 failed' line"
    else:
        assert counts == runner.Counts(passed=6)


def test_guest_errors_and_overruns_fail_even_with_a_passing_exit_code(tmp_path):
    share = _share(tmp_path, rc="0", tests=3)
    assert runner.judge(share, overran=True)[0] == 1
    (share / "guest-error").write_text("modprobe can can_raw vcan failed\n")
    code, _, why = runner.judge(share)
    assert code == 1
    assert "modprobe" in why


def test_only_the_workspace_environment_goes_into_the_guest():
    host = {
        "PATH": "/venv/bin:/usr/bin",
        "PYTHONPATH": "/ws/install/x",
        "ROS_DOMAIN_ID": "7",
        "AMENT_PREFIX_PATH": "/venv",
        "HOME": "/root",
        "TMPDIR": "/tmp",
        "SOME_TOKEN": "secret",
        "BAD-NAME": "x",
    }
    env = runner.guest_env(host, "vcan0")
    assert env["PATH"] == host["PATH"]
    assert env["PYTHONPATH"] == host["PYTHONPATH"]
    assert env["ROS_DOMAIN_ID"] == "7"
    assert env["AMENT_PREFIX_PATH"] == "/venv"
    # The root is read-only in the guest: home, temporary files and bytecode go to /run or nowhere.
    assert env["HOME"] == "/run/home"
    assert env["TMPDIR"] == "/run/tmp"
    assert env["PYTHONDONTWRITEBYTECODE"] == "1"
    assert env["BLINDGRASP_VCAN_REQUIRED"] == "1"
    assert env["BLINDGRASP_VCAN_INTERFACE"] == "vcan0"
    assert env["BLINDGRASP_DOMAIN_LOCKS"].startswith("/run/tmp/")  # the conftest's domain locks, writable
    assert "SOME_TOKEN" not in env
    assert "BAD-NAME" not in env


def test_the_guest_pytest_command_writes_nothing_into_the_repository():
    cmd = runner.pytest_command(Path("/ws/.venv/bin/python"), "/run/results/junit.xml", ["-x"])
    assert cmd[:3] == ["/ws/.venv/bin/python", "-m", "pytest"]
    assert runner.SUITE in cmd
    assert cmd[cmd.index("-m", 3) + 1] == "vcan"
    assert cmd[cmd.index("-p") + 1] == "no:cacheprovider"
    assert "--junitxml=/run/results/junit.xml" in cmd
    assert cmd[-1] == "-x"
    assert runner.pytest_command(Path("py"), "j.xml", [], paths=())[3:5] == ["-m", "vcan"]


def test_host_can_names_what_is_missing():
    state = runner.host_can("vcan97")
    assert state.state in ("no-socketcan", "no-interface")
    assert state.reason
    if state.state == "no-interface":
        assert "vcan97" in state.reason


def test_the_guest_plan_says_why_not_or_what_it_will_install():
    plan = runner.guest_plan()
    assert plan.reason
    assert set(plan.install) <= set(runner.PACKAGES)
    if plan.possible and plan.install:
        assert all(p in plan.reason for p in plan.install)


def test_the_cache_is_outside_the_repository(monkeypatch, tmp_path):
    monkeypatch.delenv("BLINDGRASP_VCAN_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert runner.cache_dir() == tmp_path / "blindgrasp" / "vcan"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert ROOT not in runner.cache_dir().parents
    monkeypatch.setenv("BLINDGRASP_VCAN_CACHE", str(tmp_path / "c"))
    assert runner.cache_dir() == tmp_path / "c"


def test_the_guest_init_script_is_executable_and_powers_off():
    script = runner.GUEST_INIT
    assert script.stat().st_mode & 0o111
    text = script.read_text()
    assert "ip link add dev vcan0 type vcan" in text
    assert "/proc/sysrq-trigger" in text
    # The exit code is written only after the job ran, and renamed into place whole.
    assert text.index('bash "$RESULTS/job.sh"') < text.index('mv "$RESULTS/rc.tmp" "$RESULTS/rc"')
