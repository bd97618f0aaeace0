from allegro_description.geometry import RIGHT_HAND
from allegro_description.postures import PARKED_FINGER


def test_the_parked_finger_is_inside_the_joint_limits_of_every_finger_it_may_park():
    assert len(PARKED_FINGER) == 4
    for finger in ("index", "middle", "ring"):
        for q, joint in zip(PARKED_FINGER, RIGHT_HAND[finger].joints, strict=True):
            assert joint.lower < q < joint.upper, (finger, q)


def test_the_parked_finger_is_flexed_toward_the_palm():
    # Clear of the grasp: every flexion joint well bent, no side swing into a neighbour.
    assert PARKED_FINGER[0] == 0.0
    assert min(PARKED_FINGER[1:]) >= 0.8
