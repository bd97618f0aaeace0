"""./blindgrasp and tools/: the README's commands, the vcan suite's place in `test`, the system-ROS set-up.

How `test` treats the vcan suite is checked with the main pytest run and the guest replaced by
stand-ins (the decisions are in tools/cli.py, not in pytest); the commands themselves run for real.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import cli  # noqa: E402
import workspace  # noqa: E402
from vcan import runner as vcan  # noqa: E402

BLINDGRASP = ROOT / "blindgrasp"


def _blindgrasp(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(BLINDGRASP), *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env=env,
        cwd=ROOT,
    )


@pytest.fixture
def main_run(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, str]]:
    """`test` with the set-up, the build and the main pytest run replaced: 3 tests passed there."""
    calls: list[dict[str, str]] = []

    def fake_pytest(paths, extra, env_extra=None) -> int:  # the signature of cli._pytest
        junit = cli._junit_option(extra)
        assert junit is not None
        Path(junit).write_text('<testsuites><testsuite tests="3" errors="0" failures="0" skipped="0"/></testsuites>')
        calls.append(dict(env_extra or {}))
        return 0

    monkeypatch.setattr(cli, "_ready", lambda: None)
    monkeypatch.setattr(cli, "_pytest", fake_pytest)
    monkeypatch.setattr(workspace, "requirement_selection", lambda: workspace.REQ_PARTS)
    return calls


def _run_test(capsys: pytest.CaptureFixture[str], *pytest_args: str) -> tuple[int, str, str]:
    code = cli.main(["test", *pytest_args])
    out, err = capsys.readouterr()
    total = [line for line in out.splitlines() if line.startswith("total: ")]
    assert len(total) == 1, out
    return code, total[0], err


def test_vcan_off_is_one_counted_skip_with_its_reason(main_run, capsys, monkeypatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setenv("BLINDGRASP_VCAN", "0")
    code, total, err = _run_test(capsys)
    assert code == 0
    assert total == "total: 3 passed, 0 failed, 1 skipped"
    assert "vcan suite skipped (counted as 1 skipped in the total): BLINDGRASP_VCAN is off" in err


@pytest.mark.parametrize("ci", ["true", "1"])
def test_in_ci_a_vcan_suite_switched_off_fails(main_run, capsys, monkeypatch, ci: str) -> None:
    monkeypatch.setenv("CI", ci)
    monkeypatch.setenv("BLINDGRASP_VCAN", "0")
    code, total, err = _run_test(capsys)
    assert code == 1
    assert total == "total: 3 passed, 1 failed, 0 skipped"
    assert "vcan suite NOT RUN, a failure in CI" in err
    assert "BLINDGRASP_VCAN is off" in err


def test_in_ci_no_possible_guest_fails(main_run, capsys, monkeypatch) -> None:
    monkeypatch.setenv("CI", "true")
    monkeypatch.delenv("BLINDGRASP_VCAN", raising=False)
    monkeypatch.setattr(vcan, "host_can", lambda *a: vcan.HostCan("no-socketcan", "this kernel has no SocketCAN"))
    monkeypatch.setattr(vcan, "guest_plan", lambda: vcan.GuestPlan(False, "not root", ["qemu-system-x86"]))
    code, total, err = _run_test(capsys)
    assert code == 1
    assert total == "total: 3 passed, 1 failed, 0 skipped"
    assert "no qemu guest can be made: not root" in err


def test_a_vcan_host_without_can_utils_fails_in_ci_and_is_a_counted_skip_elsewhere(main_run, capsys, monkeypatch):
    monkeypatch.delenv("BLINDGRASP_VCAN", raising=False)
    monkeypatch.setattr(vcan, "host_can", lambda *a: vcan.HostCan("ready", "SocketCAN with vcan0 up on this host"))
    monkeypatch.setattr(vcan, "missing_can_utils", lambda: ["candump", "cangen"])
    monkeypatch.setenv("CI", "true")
    code, total, err = _run_test(capsys)
    assert (code, total) == (1, "total: 3 passed, 1 failed, 0 skipped")
    assert "candump and cangen missing (Debian package can-utils)" in err
    monkeypatch.delenv("CI")
    code, total, err = _run_test(capsys)
    assert (code, total) == (0, "total: 3 passed, 0 failed, 1 skipped")


def test_on_a_vcan_host_the_main_run_requires_the_interface(main_run, capsys, monkeypatch) -> None:
    monkeypatch.setenv("CI", "true")
    monkeypatch.delenv("BLINDGRASP_VCAN", raising=False)
    monkeypatch.setattr(vcan, "host_can", lambda *a: vcan.HostCan("ready", "SocketCAN with vcan0 up on this host"))
    monkeypatch.setattr(vcan, "missing_can_utils", lambda: [])
    code, total, err = _run_test(capsys)
    assert (code, total) == (0, "total: 3 passed, 0 failed, 0 skipped")
    # The vcan conftest fails instead of skipping where BLINDGRASP_VCAN_REQUIRED=1.
    assert main_run == [{"BLINDGRASP_VCAN_REQUIRED": "1"}]
    assert "vcan suite: ran in the main run" in err


def test_test_paths_that_leave_the_vcan_suite_out_count_nothing_for_it(main_run, capsys, monkeypatch) -> None:
    monkeypatch.setenv("CI", "true")
    monkeypatch.setenv("BLINDGRASP_VCAN", "0")
    code, total, err = _run_test(capsys, "tests/test_lint.py")
    assert (code, total) == (0, "total: 3 passed, 0 failed, 0 skipped")
    assert "vcan suite not run: the test paths given do not include it" in err


def test_test_vcan_on_a_host_without_can_utils_fails(monkeypatch) -> None:
    monkeypatch.setattr(vcan, "missing_can_utils", lambda: ["cangen"])
    result = vcan.run_on_host(Path(sys.executable), dict(os.environ))
    assert result.code == 1
    assert result.counts == vcan.Counts(failed=1)
    assert "cangen missing on this host" in result.note


def test_help_lists_the_readmes_commands() -> None:
    result = _blindgrasp("--help")
    assert result.returncode == 0, result.stderr
    commands = [
        "setup",
        "build",
        "test",
        "test-vcan",
        "demo",
        "bench",
        "run",
        "exec",
        "trial",
        "suite",
        "report",
        "sweep",
        "rehearsal",
    ]
    for command in commands:
        assert f"    {command}" in result.stdout, command
    bad = _blindgrasp("no-such-command")
    assert bad.returncode == 2
    assert "invalid choice: 'no-such-command'" in bad.stderr


def test_setup_is_idempotent_and_exec_and_run_use_the_workspace() -> None:
    # The venv and build exist: setup finds nothing to do, twice.
    for _ in range(2):
        result = _blindgrasp("setup")
        assert result.returncode == 0, result.stderr
        assert "setup up to date" in result.stderr
    code = "import os, rclpy, blindgrasp_trials; print(os.environ['VIRTUAL_ENV'], os.environ['MPLBACKEND'])"
    result = _blindgrasp("exec", "python", "-c", code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [str(workspace.VENV), "Agg"]
    assert _blindgrasp("exec", "python", "-c", "raise SystemExit(7)").returncode == 7  # the command's exit code
    empty = _blindgrasp("exec")
    assert empty.returncode == 2
    assert "exec needs a command" in empty.stderr
    run = _blindgrasp("run", "blindgrasp_trials", "report", "--help")
    assert run.returncode == 0, run.stderr
    assert "Recompute metrics and plots from recorded bags" in run.stdout
    missing = _blindgrasp("run", "blindgrasp_trials", "no_such_tool")
    assert missing.returncode == 2
    assert "no_such_tool" in missing.stderr


def test_the_system_ros_setup_path_with_a_fake_prefix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """BLINDGRASP_SYSTEM_ROS points at a fake /opt/ros/jazzy: mode, environment and set-up follow it."""
    prefix = tmp_path / "opt" / "ros" / "jazzy"
    prefix.mkdir(parents=True)
    (prefix / "setup.bash").write_text(
        f"export ROS_DISTRO=jazzy\nexport AMENT_PREFIX_PATH={prefix}\nexport FAKE_ROS_SOURCED=yes\n"
        f"export PYTHONPATH={prefix}/lib/python3.12/site-packages${{PYTHONPATH:+:$PYTHONPATH}}\n"
    )
    probe = (
        "import json, workspace; env = workspace.runtime_env(with_workspace=False);"
        "print(json.dumps([workspace.ros_mode(), str(workspace.SYSTEM_ROS), env.get('FAKE_ROS_SOURCED'),"
        " env['AMENT_PREFIX_PATH'], env['PATH'].split(':')[0]]))"
    )
    env = {k: v for k, v in os.environ.items() if k != "BLINDGRASP_ROS"}
    env["BLINDGRASP_SYSTEM_ROS"] = str(prefix)
    result = subprocess.run(
        [sys.executable, "-c", probe], env=env, cwd=ROOT / "tools", capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    import json

    mode, system_ros, sourced, ament, first_path = json.loads(result.stdout)
    assert (mode, system_ros, sourced) == ("system", str(prefix), "yes")
    assert ament == str(prefix)  # the venv is no ament prefix with ROS from apt
    assert first_path == str(workspace.VENV / "bin")

    # The set-up: a venv that sees the system's site-packages, pip given only the stack's parts
    # (rclpy, numpy and colcon come from apt), a stamp that makes the second run a no-op.
    venv = tmp_path / "venv"
    commands: list[list[str]] = []

    def fake_run(cmd, env=None, quiet=False) -> None:  # the signature of workspace._run
        commands.append(list(cmd))
        if "venv" in cmd:
            (venv / "bin").mkdir(parents=True)
            (venv / "bin" / "python").write_text("")

    monkeypatch.setattr(workspace, "SYSTEM_ROS", prefix)
    monkeypatch.setattr(workspace, "VENV", venv)
    monkeypatch.setattr(workspace, "SETUP_STAMP", venv / ".blindgrasp-setup.json")
    monkeypatch.setattr(workspace, "_run", fake_run)
    monkeypatch.setattr(workspace, "_pybullet_needs_compiling", lambda: False)
    monkeypatch.delenv("BLINDGRASP_ROS", raising=False)
    monkeypatch.delenv("BLINDGRASP_REQUIREMENTS", raising=False)
    assert workspace.setup() is True
    assert commands[0][1:] == ["-m", "venv", "--system-site-packages", str(venv)]
    pip = commands[1]
    assert pip[:5] == [str(venv / "bin" / "python"), "-m", "pip", "--disable-pip-version-check", "install"]
    assert str(workspace.REQ_ROS) not in pip
    assert str(workspace.CONSTRAINTS) not in pip
    assert len(commands) == 2  # no wheel CMake fix-up with system ROS
    assert workspace.setup() is False
    assert len(commands) == 2
