"""Objects: inertia from geometry, surface queries, bad parameters rejected."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_sim.physics.objects import ObjectSpec, distance_gradient, signed_distance


def test_paper_prism_inertia_matches_the_paper():
    prism = ObjectSpec("prism", (0.20, 0.0354, 0.0354), mass=0.20)
    # controller.md: diag(0.0418, 0.6876, 0.6876)e-3 kg m² for the 0.2 kg prism.
    np.testing.assert_allclose(np.diag(prism.inertia()), [0.0418e-3, 0.6876e-3, 0.6876e-3], rtol=2e-3)


def test_sphere_cylinder_inertia_and_com_offset():
    sphere = ObjectSpec("sphere", (0.0375,), mass=0.2)
    np.testing.assert_allclose(sphere.inertia(), np.eye(3) * 0.4 * 0.2 * 0.0375**2)
    cyl = ObjectSpec("cylinder", (0.03, 0.1), mass=0.1)
    assert cyl.inertia()[2, 2] == pytest.approx(0.5 * 0.1 * 0.03**2)
    offset = ObjectSpec("sphere", (0.0375,), mass=0.2, com_offset=(0.01, 0.0, 0.0))
    # Parallel-axis rule by hand: I_c = 0.4 m r² = 1.125e-4; m·(|d|² I − d dᵀ) = diag(0, 2e-5, 2e-5).
    np.testing.assert_allclose(offset.inertia(), np.diag([1.125e-4, 9.25e-5, 9.25e-5]), rtol=1e-12, atol=1e-15)
    # A 3 cm offset would give 1.125e-4 − 1.8e-4 < 0 about y and z: held at half the centroid value.
    far = ObjectSpec("sphere", (0.0375,), mass=0.2, com_offset=(0.03, 0.0, 0.0))
    np.testing.assert_allclose(far.inertia(), np.diag([1.125e-4, 5.625e-5, 5.625e-5]), rtol=1e-12, atol=1e-15)
    assert 'origin xyz="0.01 0 0"' in offset.urdf()


@pytest.mark.parametrize(
    ("spec", "origin", "direction", "point", "normal"),
    [
        (ObjectSpec("sphere", (0.05,), 0.1), (-1, 0, 0), (1, 0, 0), (-0.05, 0, 0), (-1, 0, 0)),
        (ObjectSpec("cube", (0.06,), 0.1), (0, 0, 1), (0, 0, -1), (0, 0, 0.03), (0, 0, 1)),
        (ObjectSpec("prism", (0.2, 0.04, 0.02), 0.1), (0.05, -1, 0), (0, 1, 0), (0.05, -0.02, 0), (0, -1, 0)),
        (ObjectSpec("cylinder", (0.03, 0.1), 0.1), (1, 0, 0.01), (-1, 0, 0), (0.03, 0, 0.01), (1, 0, 0)),
        (ObjectSpec("cylinder", (0.03, 0.1), 0.1), (0, 0.01, 1), (0, 0, -1), (0, 0.01, 0.05), (0, 0, 1)),
    ],
)
def test_ray_hits_surface_with_outward_normal(spec, origin, direction, point, normal):
    hit = spec.ray_hit(np.array(origin, float), np.array(direction, float))
    assert hit is not None
    np.testing.assert_allclose(hit[0], point, atol=1e-12)
    np.testing.assert_allclose(hit[1], normal, atol=1e-12)
    assert abs(signed_distance(spec, hit[0])[0]) < 1e-12
    np.testing.assert_allclose(distance_gradient(spec, np.array(point) + 1e-3 * np.array(normal))[0], normal, atol=1e-6)


def test_ray_missing_the_object():
    assert ObjectSpec("sphere", (0.05,), 0.1).ray_hit(np.array([-1, 0.2, 0]), np.array([1, 0, 0])) is None
    assert ObjectSpec("cube", (0.06,), 0.1).ray_hit(np.array([-1, 0.0, 0.05]), np.array([1, 0, 0])) is None


def test_signed_distance_inside_and_outside():
    cube = ObjectSpec("cube", (0.06,), 0.1)
    np.testing.assert_allclose(
        signed_distance(cube, np.array([[0, 0, 0], [0.05, 0, 0], [0.04, 0.04, 0]])), [-0.03, 0.02, np.hypot(0.01, 0.01)]
    )


POSITIVE = "object size and mass must be positive and friction non-negative"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"shape": "teapot", "size": (0.1,), "mass": 0.1}, "unknown object shape 'teapot'"),
        ({"shape": "sphere", "size": (0.1, 0.2), "mass": 0.1}, "sphere needs 1 size values, got 2"),
        ({"shape": "sphere", "size": (float("nan"),), "mass": 0.1}, "object parameters must be finite"),
        ({"shape": "cube", "size": (0.06,), "mass": 0.0}, POSITIVE),
        ({"shape": "cube", "size": (-0.06,), "mass": 0.1}, POSITIVE),
        ({"shape": "cube", "size": (0.06,), "mass": 0.1, "friction": -1.0}, POSITIVE),
        ({"shape": "cube", "size": (0.06,), "mass": 0.1, "com_offset": (0.0, float("inf"), 0.0)}, "must be finite"),
    ],
)
def test_bad_object_parameters_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ObjectSpec(**kwargs)
