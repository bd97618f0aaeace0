"""Ending a node process that a benchmark or tool started (no rclpy: plain subprocess)."""

from __future__ import annotations

import signal
import subprocess


def interrupt(process: subprocess.Popen, timeout: float = 10.0) -> int:
    """SIGINT (a node's own clean shutdown, like Ctrl-C), SIGKILL if it is still running after timeout [s].

    Returns the exit code; a process that already ended is only waited for.
    """
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            return process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
    return process.wait()
