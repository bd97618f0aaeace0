"""Fixtures shared by every test of the workspace: ROS isolation and node processes.

Every ROS process a test starts gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID
of its own, so discovery never leaves loopback and parallel runs do not see each other.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent
INSTALL = ROOT / "install"
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def _claim_domain() -> tuple[Any, int]:
    """Claim a domain with the trial runner's lock files, so tests never meet a running trial.

    There is no fallback to an unlocked domain: a test on a domain a trial or another test run
    holds would see its nodes. The vcan guest, whose / is read-only, gets a writable lock
    directory from tools/vcan/runner.py (BLINDGRASP_DOMAIN_LOCKS under /run/tmp).
    """
    try:
        from blindgrasp_trials.orchestration.runner import DOMAIN_LOCK_DIR, claimed_domain
    except ImportError as exc:
        pytest.fail(f"blindgrasp_trials is not importable ({exc}): build the workspace with ./blindgrasp build")
    claim = claimed_domain()
    try:
        return claim, claim.__enter__()
    except OSError as exc:
        where = f"{DOMAIN_LOCK_DIR} ({exc})"
        pytest.fail(f"cannot lock a ROS domain in {where}: set BLINDGRASP_DOMAIN_LOCKS to a writable directory")


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID for this test only."""
    claim, domain = _claim_domain()
    try:
        yield domain
    finally:
        if claim is not None:
            claim.__exit__(None, None, None)


@pytest.fixture
def ros_env(ros_domain: int) -> dict[str, str]:
    """Environment for ROS processes started by this test."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(ros_domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


class NodeProcess:
    """A ROS executable started like `ros2 run`, with its output kept for failure messages."""

    def __init__(self, cmd: list[str], env: dict[str, str], log_path: Path) -> None:
        self.cmd = cmd
        self.log_path = log_path
        self._log = open(log_path, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    def output(self) -> str:
        if not self._log.closed:  # still readable after stop()
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


def executable_path(package: str, executable: str) -> Path:
    path = INSTALL / package / "lib" / package / executable
    if not path.exists():
        pytest.fail(f"{path} is missing: build the workspace with ./blindgrasp build")
    return path


@pytest.fixture
def ros_process(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """Start `install/<package>/lib/<package>/<executable>` in its own process; stopped at teardown.

    Parameters are passed as ``--ros-args -p name:=value`` (values as YAML literals).
    """
    started: list[NodeProcess] = []

    def start(package: str, executable: str, *args: str, params: dict[str, Any] | None = None) -> NodeProcess:
        cmd = [str(executable_path(package, executable)), *args]
        if params:
            cmd.append("--ros-args")
            for key, value in params.items():
                literal = str(value).lower() if isinstance(value, bool) else str(value)
                cmd += ["-p", f"{key}:={literal}"]
        node = NodeProcess(cmd, ros_env, tmp_path / f"{package}-{executable}-{len(started)}.log")
        started.append(node)
        return node

    yield start
    for node in reversed(started):
        node.stop()


@pytest.fixture
def rclpy_node(ros_domain: int) -> Iterator[Any]:
    """An rclpy node in the test process, on the test's own domain."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = rclpy.create_node(f"test_{os.getpid()}", context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def spin_until(
    node: Any, predicate: Callable[[], bool], timeout: float | None = None, *, rounds: int | None = None
) -> bool:
    """Spin a node's context until predicate() is true, for up to timeout [s] or up to ``rounds`` executor rounds.

    ``rounds`` bounds the work instead of the wall time (a bound, not a timed check): for tests whose
    outcome must not depend on the machine's load. One of the two must be given.
    """
    from rclpy.executors import SingleThreadedExecutor

    if (timeout is None) == (rounds is None):
        raise ValueError("spin_until takes a timeout or rounds, not both or neither")
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = math.inf if timeout is None else time.monotonic() + timeout
    limit = math.inf if rounds is None else rounds
    done = 0
    try:
        while done < limit and time.monotonic() < deadline:
            if predicate():
                return True
            executor.spin_once(timeout_sec=0.02)
            done += 1
        return predicate()
    finally:
        executor.remove_node(node)
        executor.shutdown()


@pytest.fixture
def spin() -> Callable[..., bool]:
    """``spin(node, predicate, timeout)`` or ``spin(node, predicate, rounds=N)``: whether the predicate came to hold."""
    return spin_until
