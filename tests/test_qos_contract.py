"""The topic table of docs/architecture.md against what the nodes really create.

The table (topic, type, publisher, QoS) and the control-subscription paragraph under it are parsed;
the simulator, controller and driver then run as the processes a lab starts, and this test's node
reads their endpoints from the ROS graph (type, publishing node, reliability: what another process
sees). DDS does not carry the history depth to other processes, so the depths are read from the
same three nodes built in this process (their publishers' and subscriptions' own QoS profiles).
"""

from __future__ import annotations

import re
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARCHITECTURE = ROOT / "docs" / "architecture.md"
# The ROS node names of the table's "publisher" words (the simulator takes commands on a second node).
NODES = {
    "sim": ("blindgrasp_sim", "blindgrasp_sim_commands"),
    "controller": ("controller",),
    "driver": ("allegro_can_driver",),
}
# Topics every rclpy node has, not part of the stack's contract.
INFRASTRUCTURE = re.compile(r"^/(rosout|parameter_events)$|/transition_event$")


@dataclass(frozen=True)
class Qos:
    reliability: str  # RELIABLE or BEST_EFFORT
    depth: int  # KEEP_LAST depth


@dataclass
class Row:
    topic: str  # absolute, as the graph shows it with no namespace
    type: str  # pkg/msg/Name
    publishers: set[str]  # table words: sim, controller, driver
    publisher_qos: Qos
    subscriber_qos: dict[str, Qos] = field(default_factory=dict)  # table word -> QoS of its subscription


def _qos(text: str) -> Qos:
    match = re.fullmatch(r"\s*(RELIABLE|BEST_EFFORT), KEEP_LAST (\d+)\s*", text)
    if match is None:
        raise ValueError(f"not a QoS of the form 'RELIABLE, KEEP_LAST 10': {text!r}")
    return Qos(match[1], int(match[2]))


def _words(text: str) -> set[str]:
    """The stack's nodes named in a publisher cell ("sim or driver (never both)", "controller, driver, sim")."""
    bare = re.sub(r"\([^)]*\)", "", text)
    return {w.strip() for w in re.split(r",| or ", bare) if w.strip() in NODES}


def parse_contract(markdown: str) -> dict[str, Row]:
    """The topic table and the control-subscription paragraph, as rows by absolute topic name."""
    section = markdown.split("## Topics", 1)[1].split("\n## ", 1)[0]
    rows: dict[str, Row] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 4 or not cells[0].startswith("`"):
            continue
        topic, msg_type, publisher, qos = (c.strip("`") for c in cells[:4])
        package, name = msg_type.split("/")
        pub_qos, _, rest = qos.partition("(")
        row = Row("/" + topic.lstrip("/"), f"{package}/msg/{name}", _words(publisher), _qos(pub_qos))
        for who, what in re.findall(r"(\w+) subscribes ((?:RELIABLE|BEST_EFFORT), KEEP_LAST \d+)", rest):
            row.subscriber_qos[who] = _qos(what)
        rows[row.topic] = row
    paragraph = re.search(r"control subscriptions \((.*?)\)\s+are (\w+, KEEP_LAST \d+)", section, re.S)
    if paragraph is None:
        raise ValueError("the control-subscription paragraph under the topic table is missing")
    control = _qos(paragraph[2])
    for topic, where in re.findall(r"`(\w+)` in the ([\w ]+?)(?:,|$)", paragraph[1].replace("\n", " ")):
        for who in re.split(r" and |, ", where):
            rows["/" + topic].subscriber_qos[who.strip()] = control
    return rows


CONTRACT = parse_contract(ARCHITECTURE.read_text())


def test_the_table_is_read_completely():
    # The parser itself: every documented topic, with the values a reader of the table sees.
    assert set(CONTRACT) == {
        "/joint_states",
        "/effort_commands",
        "/controller_state",
        "/object_state",
        "/contact_state",
        "/object_pose",
        "/tactile_contacts",
        "/clock",
        "/diagnostics",
        "/controller_markers",
        "/sim_markers",
    }
    assert CONTRACT["/joint_states"].publishers == {"sim", "driver"}
    assert CONTRACT["/tactile_contacts"].publishers == {"sim"}  # "a tactile fingertip driver" is not ours
    assert CONTRACT["/diagnostics"].publishers == {"controller", "driver", "sim"}
    assert CONTRACT["/object_pose"].subscriber_qos == {"controller": Qos("BEST_EFFORT", 10)}
    assert CONTRACT["/joint_states"].subscriber_qos == {"controller": Qos("BEST_EFFORT", 1)}
    assert CONTRACT["/effort_commands"].subscriber_qos == {
        "sim": Qos("BEST_EFFORT", 1),
        "driver": Qos("BEST_EFFORT", 1),
    }
    assert all(row.publisher_qos == Qos("RELIABLE", 10) for row in CONTRACT.values())
    with pytest.raises(ValueError, match="KEEP_LAST"):
        _qos("RELIABLE, KEEP_ALL")


def _node_word(node_name: str) -> str | None:
    return next((word for word, names in NODES.items() if node_name in names), None)


@pytest.mark.integration
@pytest.mark.slow  # the simulator plans its start-up grasp before it offers any topic
def test_the_running_nodes_keep_the_table(ros_process, rclpy_node, spin):
    procs = [
        ros_process("blindgrasp_sim", "sim"),
        ros_process("blindgrasp_controller", "controller"),
        ros_process(
            "allegro_can_driver",
            "driver",
            params={"interface": "virtual", "channel": f"qos-{uuid.uuid4().hex[:8]}", "emulate_hand": True},
        ),
    ]

    def publishers(topic: str) -> set[str]:
        return {w for e in rclpy_node.get_publishers_info_by_topic(topic) if (w := _node_word(e.node_name))}

    def everything_offered() -> bool:
        return all(publishers(t) >= row.publishers for t, row in CONTRACT.items())

    def all_up() -> bool:
        names = set(rclpy_node.get_node_names())
        return all(n in names for ns in NODES.values() for n in ns) and all(publishers(t) for t in CONTRACT)

    # Every node up and every topic offered by someone; then a bound for the rest of discovery (a
    # topic the table gives to the wrong node is a difference below, not a long wait).
    assert spin(rclpy_node, all_up, timeout=300), "\n".join(f"{p.cmd[0]}:\n{p.output()}" for p in procs)
    spin(rclpy_node, everything_offered, timeout=30)
    for p in procs:
        assert p.alive(), p.output()

    problems = []
    for topic, row in CONTRACT.items():
        for e in rclpy_node.get_publishers_info_by_topic(topic):
            word = _node_word(e.node_name)
            if word is None:
                continue  # this test's own node
            got = (word, e.topic_type, e.qos_profile.reliability.name)
            if got != (word, row.type, row.publisher_qos.reliability) or word not in row.publishers:
                problems.append(f"{topic} published by {e.node_name}: {got[1:]}, table: {row}")
        for e in rclpy_node.get_subscriptions_info_by_topic(topic):
            word = _node_word(e.node_name)
            if word in row.subscriber_qos:
                want = row.subscriber_qos[word].reliability
                if (e.topic_type, e.qos_profile.reliability.name) != (row.type, want):
                    problems.append(
                        f"{topic} subscribed by {e.node_name}: {e.qos_profile.reliability.name}, table {want}"
                    )
        for word in row.subscriber_qos:
            subscribers = {_node_word(e.node_name) for e in rclpy_node.get_subscriptions_info_by_topic(topic)}
            if word not in subscribers:
                problems.append(f"{topic}: the table says {word} subscribes; it does not")
    # And nothing the stack publishes is missing from the table.
    for topic, _types in rclpy_node.get_topic_names_and_types():
        ours = publishers(topic)
        if ours and topic not in CONTRACT and not INFRASTRUCTURE.search(topic):
            problems.append(f"{topic} published by {sorted(ours)} is not in docs/architecture.md")
    assert not problems, "\n".join(problems)


def _endpoints(node) -> list[tuple[str, str, object]]:
    """(kind, absolute topic, QoS profile) of a node's own publishers and subscriptions."""
    return [("pub", p.topic_name, p.qos_profile) for p in node.publishers] + [
        ("sub", s.topic_name, s.qos_profile) for s in node.subscriptions
    ]


@pytest.mark.integration
@pytest.mark.slow
def test_the_nodes_own_profiles_keep_the_depths(ros_domain):
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy

    from allegro_can_driver.node import AllegroDriver
    from blindgrasp_controller.node import ControllerNode
    from blindgrasp_sim.node import SimNode

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    built = []
    try:
        driver_params = {"interface": "virtual", "channel": f"qos-{uuid.uuid4().hex[:8]}", "emulate_hand": True}
        driver = AllegroDriver(
            context=context, parameter_overrides=[Parameter(k, value=v) for k, v in driver_params.items()]
        )
        built.append(driver)
        controller = ControllerNode(context=context)
        built.append(controller)
        sim = SimNode(context=context)
        built.append(sim)
        per_word = {
            "driver": _endpoints(driver),
            "controller": _endpoints(controller),
            "sim": _endpoints(sim) + _endpoints(sim._cmd_node),  # its command subscriptions' own node
        }
        problems = []
        for word, endpoints in per_word.items():
            for kind, topic, qos in endpoints:
                row = CONTRACT.get(topic)
                if row is None:
                    continue
                want = row.publisher_qos if kind == "pub" else row.subscriber_qos.get(word)
                if want is None:
                    continue  # a subscription the table says nothing about (the sim reads controller_state)
                got = (qos.reliability.name, qos.history, qos.depth)
                if got != (want.reliability, HistoryPolicy.KEEP_LAST, want.depth):
                    problems.append(f"{word} {kind} {topic}: {got}, table {want}")
            offered = {topic for kind, topic, _ in endpoints if kind == "pub"}
            missing = {t for t, row in CONTRACT.items() if word in row.publishers} - offered
            if missing:
                problems.append(f"{word} does not publish {sorted(missing)}")
        assert not problems, "\n".join(problems)
    finally:
        for node in reversed(built):
            if isinstance(node, AllegroDriver):
                node.shutdown_hardware()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
