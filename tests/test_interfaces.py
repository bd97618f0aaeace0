"""The generated interfaces of blindgrasp_msgs: fields, constants, units in the definitions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

MSGS_DIR = Path(__file__).resolve().parent.parent / "src" / "blindgrasp_msgs"


def test_controller_state_round_trips_through_cdr():
    from blindgrasp_msgs.msg import ControllerState

    msg = ControllerState(controller="proposed", mode=ControllerState.MODE_TRACK, cycle=42)
    msg.x = [0.01, 0.02, 0.10, 0.0, 0.1, -0.2]
    msg.in_tolerance = [True, False, True, True, True, False]
    msg.loop_period = 0.003
    back = deserialize_message(serialize_message(msg), ControllerState)
    assert back.controller == "proposed"
    assert back.cycle == 42
    np.testing.assert_allclose(back.x, msg.x)
    assert list(back.in_tolerance) == [True, False, True, True, True, False]
    assert back.loop_period == pytest.approx(0.003)


def test_service_constants_and_defaults():
    from blindgrasp_msgs.srv import ApplyWrench, ResetScenario, SetControllerMode, SetReference, StepSimulation

    assert (
        SetReference.Request.FRAME_INITIAL,
        SetReference.Request.FRAME_CURRENT,
        SetReference.Request.FRAME_ABSOLUTE,
    ) == (0, 1, 2)
    assert SetControllerMode.Request.MODE_OFF == 0
    assert SetControllerMode.Request.MODE_TRACK == 2
    assert (SetControllerMode.Request.MODE_POSTURE, SetControllerMode.Request.MODE_GRAVITY) == (3, 4)
    assert SetControllerMode.Request.MODE_GRASP == 5
    assert SetControllerMode.Request().posture == ""
    req = SetReference.Request()
    assert len(req.tolerance) == 6
    assert len(SetReference.Response().reference_goal) == 6
    assert ResetScenario.Request().scenario == ""
    assert ApplyWrench.Request().wrench.force.z == 0.0
    assert StepSimulation.Response().sim_time == 0.0


def test_contact_and_object_messages():
    from blindgrasp_msgs.msg import ContactState, FingertipContact, ObjectState

    state = ContactState(fingertips=[FingertipContact(finger="index", in_contact=True, normal_force=1.5)])
    back = deserialize_message(serialize_message(state), ContactState)
    assert back.fingertips[0].finger == "index"
    assert back.fingertips[0].normal_force == pytest.approx(1.5)
    obj = ObjectState(dropped=True, drop_time=1.94, contacts=2)
    assert deserialize_message(serialize_message(obj), ObjectState).drop_time == pytest.approx(1.94)


@pytest.mark.parametrize("path", sorted(MSGS_DIR.glob("*/*.[ms][sr][gv]")), ids=lambda p: p.name)
def test_every_field_documents_its_meaning(path):
    for line in path.read_text().splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith("#") or stripped == "---":
            continue
        assert "#" in stripped, f"{path.name}: field without a comment (units/meaning): {stripped}"
        name = stripped.split("#")[0].split()[1]
        assert name == name.lower() or name.isupper(), f"{path.name}: {name} is not snake_case"


def test_cmake_lists_every_interface_file():
    cmake = (MSGS_DIR / "CMakeLists.txt").read_text()
    for path in MSGS_DIR.glob("*/*.[ms][sr][gv]"):
        assert f'"{path.parent.name}/{path.name}"' in cmake
