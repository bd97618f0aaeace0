"""grasp_search: the placement search ranks the sphere's scenario placement first on a small grid."""

from __future__ import annotations

import numpy as np

from blindgrasp_sim.physics import PhysicsSettings, get_scenario


def test_the_sphere_placement_is_the_best_of_its_neighbours(grasp_search):
    placement = get_scenario("sphere").grasp.placement
    assert placement is not None
    x, y, z = placement
    axes = (np.array([x - 0.01, x]), np.array([y - 0.01, y]), np.array([z - 0.01, z, z + 0.01]))
    found = grasp_search.search("sphere", [0.4], axes, PhysicsSettings().tip_radius, jobs=1)
    assert found, "no reachable placement on the grid"
    best = found[0]
    np.testing.assert_allclose(best.centre, placement, atol=1e-9)
    assert best.score > 0.0  # every motion made with the posture inside its limits
    assert all(c.score <= best.score for c in found)
    assert [c.score for c in found] == sorted((c.score for c in found), reverse=True)
    # A sphere 3 cm in front of the palm would sit in it (its face is at x = 0.011 m): skipped.
    assert grasp_search.evaluate("sphere", 0.4, [(0.03, y, z)], PhysicsSettings().tip_radius) == []


def test_the_command_line_prints_the_ranking(grasp_search, capsys):
    assert grasp_search.main(["cube", "--tilts", "0.4", "--x", "0.09", "0.09", "0.01", "--y", "0.03", "0.03", "0.01",
                              "--z", "-0.01", "-0.01", "0.01", "--jobs", "1"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "1 reachable placements of 'cube'" in out
    assert "centre (+0.090, +0.030, -0.010) m" in out
