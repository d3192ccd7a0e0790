"""The wire contract module (kick_ros.contract) against the documents that state the contract:
shared/design/architecture.md's topic table, services and diagrams, and the README's
interface sections (each node's Subscribers, Publishers, Services and Clients, the QoS
sentence, the graph). Every topic, service, type, QoS word, joint list, frame and status
name the documents give must be the module's, and every topic and service of the module
must be in the README; the message and service types must exist where ROS is installed."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from kick_ros import contract

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
ARCHITECTURE_CANDIDATES = (ROOT / "shared" / "design" / "architecture.md",
                           ROOT.parents[1] / "shared" / "design" / "architecture.md",
                           Path("/work/shared/design/architecture.md"))

TOPICS = {t.name: t for t in contract.TOPICS}
SERVICES = {s.name: s for s in contract.SERVICES}
#: A ROS name in backticks: absolute or node-private.
_NAME = r"`(~?/[\w/]+)`"


def _architecture() -> str:
    for path in ARCHITECTURE_CANDIDATES:
        if path.is_file():
            return path.read_text()
    pytest.skip("shared/design/architecture.md is not next to this checkout")


def _full_type(short: str, kind: str) -> str:
    """``pkg/Type`` -> ``pkg/msg/Type`` (or ``srv``); a full name stays as it is."""
    parts = short.split("/")
    return short if len(parts) == 3 else f"{parts[0]}/{kind}/{parts[1]}"


def _interface_text() -> str:
    """The README from "## ROS 2 interface" up to "## Recording" (the node and hardware
    sections)."""
    start = README.index("\n## ROS 2 interface\n")
    return README[start:README.index("\n## Recording", start)]


def _bullets() -> list[tuple[str, str, str]]:
    """``(node, subsection, bullet text)`` for every bullet under a ``#### Subscribers``,
    ``Publishers``, ``Services`` or ``Clients`` heading of a ``### node`` section."""
    out = []
    node = sub = None
    bullet: list[str] = []

    def flush() -> None:
        if bullet and node and sub:
            out.append((node, sub, " ".join(line.strip() for line in bullet)))
        bullet.clear()

    for line in _interface_text().splitlines():
        if line.startswith("### "):
            flush()
            node, sub = line[4:].strip(), None
        elif line.startswith("#### "):
            flush()
            sub = line[5:].strip()
            if sub not in ("Subscribers", "Publishers", "Services", "Clients"):
                sub = None
        elif line.startswith("- "):
            flush()
            bullet.append(line[2:])
        elif bullet and line.startswith("  "):
            bullet.append(line)
        else:
            flush()
    flush()
    return out


def _bullet_head(text: str) -> tuple[list[str], str | None, str]:
    """The names a bullet is about, the type in its first parenthesis (None if it gives
    none), and that parenthesis' text."""
    names = []
    rest = text
    while True:
        m = re.match(r"\s*,?\s*" + _NAME, rest)
        if not m:
            break
        names.append(m.group(1))
        rest = rest[m.end():]
    paren = re.match(r"\s*\(([^)]*)\)", rest)
    inner = paren.group(1) if paren else ""
    kind = re.match(r"`([\w]+/(?:msg|srv)/\w+)`", inner)
    return names, (kind.group(1) if kind else None), inner


def _resolve(name: str, node: str) -> str:
    return f"/{node}/{name[2:]}" if name.startswith("~/") else name


def _check_qos(topic: contract.Topic, words: str, where: str) -> None:
    """QoS words in ``words`` (transient local / volatile, depth N) agree with the contract."""
    if re.search(r"transient[ -]local", words):
        assert topic.qos.transient_local, f"{where}: says transient local"
    if re.search(r"\bvolatile\b", words):
        assert not topic.qos.transient_local, f"{where}: says volatile"
    for depth in re.findall(r"\bdepth (\d+)\b", words):
        assert int(depth) == topic.qos.depth, f"{where}: says depth {depth}"


# ------------------------------------------------------------------ the module itself
def test_names_are_unique_and_well_formed():
    assert len(TOPICS) == len(contract.TOPICS) and len(SERVICES) == len(contract.SERVICES)
    for t in contract.TOPICS:
        assert re.fullmatch(r"(/[a-z_]+)+", t.name), t.name
        assert re.fullmatch(r"\w+/msg/\w+", t.type), t.type
        assert t.qos.depth >= 1
    for s in contract.SERVICES:
        assert re.fullmatch(r"/[a-z_]+/[a-z_]+", s.name), s.name
        assert re.fullmatch(r"\w+/srv/\w+", s.type), s.type
    assert not set(TOPICS) & set(SERVICES)
    assert contract.STATE_JOINTS[:len(contract.PLAN_JOINTS)] == contract.PLAN_JOINTS
    assert contract.MONITOR_ARM.private == "~/arm"
    assert contract.SIM_MARKERS.private == "~/markers"
    assert set(contract.RECORDED_TOPICS) <= set(contract.TOPICS)


def test_the_types_exist():
    pytest.importorskip("rclpy")
    import importlib

    for name, type_name in [*((t.name, t.type) for t in contract.TOPICS),
                            *((s.name, s.type) for s in contract.SERVICES)]:
        pkg, kind, cls = type_name.split("/")
        assert hasattr(importlib.import_module(f"{pkg}.{kind}"), cls), (name, type_name)


def test_the_nodes_profiles_are_the_contracts():
    pytest.importorskip("rclpy")
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS
    from kick_ros.nodes.common import qos_profile

    for t in contract.TOPICS:
        p = qos_profile(t)
        assert p.depth == t.qos.depth
        assert (p.durability == DurabilityPolicy.TRANSIENT_LOCAL) == t.qos.transient_local
        assert (p.reliability == ReliabilityPolicy.RELIABLE) == t.qos.reliable
    assert [(r.name, r.type_name) for r in CONTRACT_TOPICS] == \
        [(t.name, t.type) for t in contract.RECORDED_TOPICS]


# ------------------------------------------------------------------ architecture.md
def test_architecture_topic_table_is_the_contract():
    text = _architecture()
    rows = re.findall(r"^\| `(/[\w/]+)` \| `([\w/]+)` \|[^|]*\|([^\n]*)\|$", text, re.M)
    assert len(rows) >= 7, "the architecture's topic table"
    for name, short, notes in rows:
        assert name in TOPICS, f"architecture.md: {name} is not in kick_ros.contract"
        assert TOPICS[name].type == _full_type(short, "msg"), name
        _check_qos(TOPICS[name], notes, f"architecture.md {name}")
        for joints in re.findall(r"(?:joint_names|joints|names) `\[([\w, ]+)\]`", notes):
            names = tuple(j.strip() for j in joints.split(","))
            assert names in (contract.PLAN_JOINTS, contract.STATE_JOINTS), (name, names)
        for frame in re.findall(r"frame `(\w+)`", notes):
            assert frame == contract.WALL_FRAME, name


def test_architecture_services_are_the_contract():
    text = _architecture()
    groups = re.findall(r"((?:`/[\w/]+`,?\s*)+)\(`([\w/]+)`", text)
    found = 0
    for names, short in groups:
        for name in re.findall(_NAME, names):
            assert name in SERVICES, f"architecture.md: service {name} is not in the contract"
            assert SERVICES[name].type == _full_type(short, "srv"), name
            found += 1
    assert found >= 5, "the architecture's services"


def test_architecture_graph_names_only_contract_topics():
    text = _architecture()
    graph = text[text.index("```\n") + 4:]
    graph = graph[:graph.index("```")]
    names = set(re.findall(r"(/[a-z_]+(?:/[a-z_]+)*)", graph))
    assert names, "the architecture's node graph"
    assert names <= set(TOPICS), names - set(TOPICS)


def test_architecture_joint_names_and_controller_are_the_contract():
    text = _architecture()
    m = re.search(r"with joints `\[([\w, ]+)\]`", text)
    assert m and tuple(j.strip() for j in m.group(1).split(",")) == contract.PLAN_JOINTS
    # a JointGroupEffortController named N listens on /N/commands
    m = re.search(r"JointGroupEffortController`\s+named `(\w+)`", text)
    assert m and contract.EFFORT_COMMANDS.name == f"/{m.group(1)}/commands"
    m = re.search(r"force_torque_sensor_broadcaster` named `(\w+)`", text)
    assert m and contract.TOE_WRENCH.name == f"/{m.group(1)}/wrench"


# ------------------------------------------------------------------ the README
def test_readme_bullets_are_the_contract():
    bullets = _bullets()
    assert len(bullets) >= 40, f"the README's interface bullets: {len(bullets)}"
    for node, sub, text in bullets:
        names, type_name, inner = _bullet_head(text)
        where = f"README {node} {sub}: {text[:60]}"
        if not names:  # a topic named by a parameter (rail_topic), not by the contract
            assert re.match(r"`\w+`", text), where
            continue
        for raw in names:
            name = _resolve(raw, node)
            if sub in ("Services", "Clients"):
                assert name in SERVICES, f"{where}: service {name} is not in the contract"
                if type_name:
                    assert SERVICES[name].type == type_name, where
                continue
            assert name in TOPICS, f"{where}: topic {name} is not in the contract"
            topic = TOPICS[name]
            if type_name:
                assert topic.type == type_name, where
            _check_qos(topic, inner, where)
            for joints in re.findall(r"(?:joint_names|names) `\[([\w, ]+)\]`", text):
                got = tuple(j.strip() for j in joints.split(","))
                want = (contract.STATE_JOINTS if name == contract.JOINT_STATES.name
                        else contract.PLAN_JOINTS)
                assert got == want, where
            for frame in re.findall(r"\bframe `(\w+)`", text):
                assert frame == contract.WALL_FRAME, where
            for status in re.findall(r"status `(kick_ros/\w+)`", text):
                assert status == contract.status_name(node) or \
                    status == contract.MONITOR_STATUS, where


def test_every_contract_topic_and_service_is_in_the_readme():
    documented = {_resolve(n, node) for node, _sub, text in _bullets()
                  for n in _bullet_head(text)[0]}
    missing = sorted(set(TOPICS) - documented) + sorted(set(SERVICES) - documented)
    assert not missing, f"not in the README's interface sections: {missing}"


def test_readme_qos_sentence_and_graph_are_the_contract():
    text = _interface_text()
    sentence = text[text.index("QoS: "):]
    sentence = sentence[:sentence.index("\n\n")]
    checked = 0
    for clause in sentence.split(";"):
        for name in re.findall(_NAME, clause):
            _check_qos(TOPICS[name], clause, f"README QoS sentence: {clause.strip()}")
            checked += 1
    assert checked >= 3, "the README's QoS sentence names the state topics and the plan"
    graph = text[text.index("```text\n") + 8:]
    graph = graph[:graph.index("```")]
    names = set(re.findall(r"(/[a-z_]+(?:/[a-z_]+)*)", graph))
    assert names and names <= set(TOPICS), names - set(TOPICS)


def test_the_checks_can_fail():
    """The parsers see a wrong type, a wrong QoS word and an unknown name."""
    names, type_name, inner = _bullet_head(
        "`/kick/plan` (`trajectory_msgs/msg/JointTrajectory`, volatile, depth 3): x")
    assert names == ["/kick/plan"] and type_name == "trajectory_msgs/msg/JointTrajectory"
    with pytest.raises(AssertionError):
        _check_qos(TOPICS[names[0]], inner, "probe")
    names, _, _ = _bullet_head("`/monitor/arm`, `~/disarm` (`std_srvs/srv/Trigger`)")
    assert [_resolve(n, "monitor") for n in names] == ["/monitor/arm", "/monitor/disarm"]
    assert "/kick/plans" not in TOPICS


# ------------------------------------------------------------------ the nodes as they run
#: rclpy's own endpoints of every node (parameters, lifecycle, type descriptions, logging,
#: the TimeSource's /clock subscription under use_sim_time).
_RCLPY_OWN = ("/parameter_events", "/rosout", "/clock")
_RCLPY_OWN_SUFFIXES = ("/transition_event", "_parameters", "_parameters_atomically",
                       "/get_parameter_types", "/get_type_description", "/change_state",
                       "/get_state", "/get_available_states", "/get_available_transitions",
                       "/get_transition_graph")


def _documented(node: str) -> dict[str, dict[str, str | None]]:
    """The README's endpoints of one node: subsection -> name -> type (None: not given)."""
    out: dict[str, dict[str, str | None]] = {}
    for n, sub, text in _bullets():
        if n != node:
            continue
        names, type_name, _ = _bullet_head(text)
        for raw in names:
            out.setdefault(sub, {})[_resolve(raw, node)] = type_name
        if sub in ("Services", "Clients"):  # "`/a` instead of `/b` with ..." in the text
            for raw in re.findall(_NAME, text):
                if _resolve(raw, node) in SERVICES:
                    out[sub].setdefault(_resolve(raw, node), None)
    return out


def _running(node: object, names: tuple[str, ...]) -> dict[str, dict[str, str]]:
    """What the node (with its private helper nodes ``names``) has on the graph."""
    found: dict[str, dict[str, str]] = {"Publishers": {}, "Subscribers": {}, "Services": {},
                                        "Clients": {}}
    queries = {"Publishers": node.get_publisher_names_and_types_by_node,
               "Subscribers": node.get_subscriber_names_and_types_by_node,
               "Services": node.get_service_names_and_types_by_node,
               "Clients": node.get_client_names_and_types_by_node}
    for sub, query in queries.items():
        for name in names:
            for topic, types in query(name, "/"):
                if not topic.endswith(_RCLPY_OWN_SUFFIXES):
                    found[sub][topic] = types[0]
    return found


def _published(found: dict[str, dict[str, str]], topic: str) -> dict[str, dict[str, str]]:
    assert topic in found["Publishers"], f"{topic} not on the graph yet"
    return found


def _union(*found: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
    return {sub: {k: v for f in found for k, v in f[sub].items()} for sub in found[0]}


def _compare(node_name: str, running: dict[str, dict[str, str]]) -> None:
    documented = _documented(node_name)
    for sub, got in running.items():
        want = documented.get(sub, {})
        extra = {t for t in got if t not in want and t not in _RCLPY_OWN}
        assert not extra, f"{node_name} {sub}: not in the README: {sorted(extra)}"
        missing = set(want) - set(got)
        assert not missing, f"{node_name} {sub}: in the README, not on the node: {missing}"
        for name, type_name in want.items():
            assert type_name in (None, got[name]), (node_name, name, got[name])


@pytest.fixture
def ros_context():
    pytest.importorskip("rclpy")
    import os

    import rclpy

    from conftest import domain_id

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id("contract"))
    yield context
    rclpy.try_shutdown(context=context)


def _wait_for_graph(check, timeout_s: float = 10.0):
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return check()
        except AssertionError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def test_the_monitor_has_the_endpoints_the_readme_lists(ros_context):
    from rclpy.parameter import Parameter

    from kick_ros.nodes.common import autostart
    from kick_ros.nodes.monitor_node import MonitorNode

    node = MonitorNode(context=ros_context, parameter_overrides=[
        Parameter("autostart", value=False), Parameter("use_sim_time", value=True)])
    try:
        assert autostart(node)
        _wait_for_graph(lambda: _compare(contract.MONITOR_NODE, _running(
            node, (contract.MONITOR_NODE, f"{contract.MONITOR_NODE}_intake",
                   f"{contract.MONITOR_NODE}_joint_states_intake",
                   f"{contract.MONITOR_NODE}_wrench_intake"))))
    finally:
        node.destroy_node()


def test_sim_node_and_the_optimizer_have_the_endpoints_the_readme_lists(ros_context):
    from rclpy.parameter import Parameter

    from kick_ros.cli.simulate import default_plan_path
    from kick_ros.nodes.common import autostart
    from kick_ros.nodes.optimizer_node import OptimizerNode
    from kick_ros.nodes.sim_node import SimNode

    sim = SimNode(context=ros_context, parameter_overrides=[Parameter("autostart",
                                                                      value=False)])
    try:
        assert autostart(sim)
        _wait_for_graph(lambda: _compare(contract.SIM_NODE, _running(
            sim, (contract.SIM_NODE, f"{contract.SIM_NODE}_actuator"))))
    finally:
        sim.destroy_node()
    # the optimizer's endpoints in both executions (the README lists their union)
    found = []
    for execution in ("stream", "timed"):
        opt = OptimizerNode(context=ros_context, parameter_overrides=[
            Parameter("plan_file", value=str(default_plan_path())),
            Parameter("use_sim_time", value=True), Parameter("execution", value=execution)])
        try:
            found.append(_wait_for_graph(lambda: _published(
                _running(opt, (contract.OPTIMIZER_NODE,)), contract.PLAN.name)))
        finally:
            opt.destroy_node()
    _compare(contract.OPTIMIZER_NODE, _union(*found))
