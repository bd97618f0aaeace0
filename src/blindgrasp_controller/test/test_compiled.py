"""The compiled kinematics (numba) against the NumPy forms in hand_model they stand in for."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from blindgrasp_controller import compiled
from blindgrasp_controller.hand_model import HandModel, cross

needs_numba = pytest.mark.skipif(not compiled.ENABLED, reason="numba is not installed (or BLINDGRASP_NO_JIT=1)")


def _models() -> list[HandModel]:
    rng = np.random.default_rng(3)
    default = HandModel()
    other = HandModel(
        tip_points=rng.normal(scale=0.005, size=(4, 3)),
        link_masses=default.link_masses * rng.uniform(0.5, 1.5, size=(4, 5)),
        joint_xyz=default.joint_xyz + rng.normal(scale=0.002, size=(4, 4, 3)),
        joint_axes=default.joint_axes + rng.normal(scale=0.05, size=(4, 4, 3)),
    )
    return [default, other]


def _both(model: HandModel, q: np.ndarray, g: np.ndarray) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    out = []
    for flag in (True, False):
        model.compiled = flag
        kin = model.forward(q)
        arrays = (kin.joint_origins, kin.joint_axes, kin.tip_frames, kin.tip_rotations, kin.tip_points, kin.coms)
        out.append((*arrays, model.gravity_torques_from(kin, g)))
    model.compiled = compiled.ENABLED
    return out[0], out[1]


@needs_numba
@pytest.mark.parametrize("which", [0, 1])
def test_forward_and_gravity_equal_the_numpy_forms_to_round_off(which):
    model = _models()[which]
    rng = np.random.default_rng(which)
    names = ("origins", "axes", "tip_frames", "tip_rotations", "tip_points", "coms", "gravity")
    for _ in range(50):
        q = rng.uniform(model.limits[:, 0], model.limits[:, 1])
        g = rng.normal(scale=5.0, size=3)
        fast, reference = _both(model, q, g)
        for name, a, b in zip(names, fast, reference, strict=True):
            assert a.shape == b.shape, name
            np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-14, err_msg=name)
        assert np.abs(fast[-1]).max() > 1e-4  # the gravity torques compared are not all zero


@needs_numba
@pytest.mark.parametrize("fingers", [[0, 1, 3], [0, 1, 2, 3], [3, 1, 0]])
def test_columns_are_the_cross_products_of_axes_and_levers(fingers):
    model = HandModel()
    rng = np.random.default_rng(7)
    kin = model.forward(rng.uniform(model.limits[:, 0], model.limits[:, 1]))
    f = np.array(fingers)
    tips = kin.tip_points[f] + rng.normal(scale=0.01, size=(len(f), 3))  # contact points off the tips, too
    expected = cross(kin.joint_axes[f], tips[:, None, :] - kin.joint_origins[f])
    np.testing.assert_allclose(compiled.columns(kin.joint_axes, kin.joint_origins, f, tips), expected, atol=1e-16)


def test_warm_compiles_when_numba_is_there():
    assert compiled.warm() is compiled.ENABLED


def test_no_jit_in_the_environment_keeps_the_numpy_forms():
    env = {**os.environ, "BLINDGRASP_NO_JIT": "1"}
    code = (
        "from blindgrasp_controller import compiled; from blindgrasp_controller.hand_model import HandModel;"
        "print(compiled.ENABLED, compiled.forward, HandModel().compiled)"
    )
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["False", "None", "False"]


@needs_numba
def test_a_read_only_install_keeps_the_numpy_forms(tmp_path: Path):
    """No writable cache directory (the vcan guest's read-only root): NumPy, not a compile in every process."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1) for a read-only mount")
    shutil.copy(compiled.__file__, tmp_path / "kernels.py")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "BLINDGRASP_NO_JIT")}
    env["HOME"] = "/proc/no-home"  # no user-wide cache either
    script = (
        f"mount --bind {tmp_path} {tmp_path} && mount -o remount,bind,ro {tmp_path} && "
        f"{sys.executable} -c 'import sys; sys.path.insert(0, \"{tmp_path}\"); import kernels; print(kernels.ENABLED)'"
    )
    result = subprocess.run(["unshare", "-m", "sh", "-c", script], env=env, capture_output=True, text=True, check=False)
    if result.returncode != 0 and result.stderr.startswith(("unshare:", "mount:")):
        pytest.skip(f"no private read-only mount here: {result.stderr.strip()[:200]}")
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() == ["False"]
