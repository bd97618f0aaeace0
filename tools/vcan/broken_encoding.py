#!/usr/bin/env python3
"""Show that the vcan suite catches a broken frame encoding (issue 7's "must show").

Clones the committed repository into a scratch directory, breaks the driver's set-torque encoder
there (big-endian instead of the V4's little-endian int16, as an encoder bug would), runs
``./blindgrasp test-vcan`` in the clone and expects it to fail: the emulated hand decodes
little-endian as a real V4 does and is driven the wrong way, and the frames on the wire differ
from the bytes the suite expects. The work tree here is never touched; the clone is removed.

    python3 tools/vcan/broken_encoding.py          # exit 0: the suite failed as it must
    python3 tools/vcan/broken_encoding.py --keep   # keep the clone to look at

The clone reuses this repository's virtual environment (BLINDGRASP_VENV) to skip a 35 s set-up;
it builds its own install/.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CODEC = Path("src/allegro_can_driver/allegro_can_driver/protocol/codec.py")
# The one line that packs a set-torque payload, and its broken twin.
GOOD = "return _msg(MessageId.SET_TORQUE_0 + _finger(finger), device_id, _INT16X4.pack(*values))"
BROKEN = 'return _msg(MessageId.SET_TORQUE_0 + _finger(finger), device_id, struct.pack(">4h", *values))'


def main(argv: list[str] | None = None) -> int:
    """Clone, break, run, judge."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", action="store_true", help="keep the scratch clone")
    parser.add_argument("pytest_args", nargs=argparse.REMAINDER, help="extra arguments for test-vcan")
    args, unknown = parser.parse_known_args(argv)
    args.pytest_args = [*unknown, *args.pytest_args]  # pytest options before any path
    scratch = Path(tempfile.mkdtemp(prefix="blindgrasp-broken-"))
    clone = scratch / "repo"
    try:
        subprocess.run(["git", "clone", "--quiet", "--local", str(ROOT), str(clone)], check=True)
        codec = clone / CODEC
        text = codec.read_text()
        if text.count(GOOD) != 1:
            print(f"cannot find the set-torque encoder line in {CODEC}; update GOOD in {__file__}", file=sys.stderr)
            return 2
        codec.write_text(text.replace(GOOD, BROKEN))
        print(f"broke the set-torque encoding in the scratch clone {clone}:\n  - {GOOD}\n  + {BROKEN}", flush=True)
        env = dict(os.environ, BLINDGRASP_VENV=str(ROOT / ".venv"))
        started = time.monotonic()
        cmd = [str(clone / "blindgrasp"), "test-vcan", *args.pytest_args]
        code = subprocess.run(cmd, cwd=clone, env=env, check=False).returncode
        seconds = time.monotonic() - started
    finally:
        if args.keep:
            print(f"kept {scratch}")
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    if code == 0:
        print(f"FAILURE OF THE SUITE: a big-endian torque encoding passed the vcan suite ({seconds:.0f} s)")
        return 1
    print(f"as it must, the vcan suite failed on the broken encoding (exit code {code}, {seconds:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
