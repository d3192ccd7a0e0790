"""Bad configuration: every parameter of every node, every field of the config and plan files.

Cases are generated from what the code declares, so a new parameter or field is covered
without editing this file:

* node parameters: from each node's ``PARAMS`` (kick_ros.nodes.common.ParamSpec) --
  monitor, sim_node, optimizer, playback -- each given a wrong type, a value out of
  range (each end; non-finite; wrong array length; an element out of range; a string
  not among the choices), no value, and a misspelt (unknown) name; files that do not
  exist for the file parameters. Each node is built in this process with
  ``parameter_overrides`` (lifecycle nodes: then ``configure``);
* the params files config/{monitor,sim_node,optimizer_node}.yaml, one key at a time
  changed in the YAML text (wrong type, out of range, no value, unknown key) and given
  as ``--params-file`` to rcl, as ``ros2 run`` does;
* config/robot.yaml (load_params), config/optimizer.yaml (load_presets) and the plan
  format (load_plan on kick_ros/data/default_plan.yaml), field by field;
* the executables, a few cases each, as subprocesses.

Each bad case must give a one-line error naming the parameter or field, and no node may
start half-configured: the configure transition fails and leaves the node unconfigured
(lifecycle nodes), the constructor raises (plain nodes), and in either case no
publisher, subscription or timer of the node's own was created. The number of cases is
printed (``pytest -s``) and asserted to be what the specs generate.
"""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("bad_config")
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import pytest  # noqa: E402
import rclpy  # noqa: E402
import yaml  # noqa: E402
from lifecycle_msgs.msg import State  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from kick_ros.core.design import load_presets  # noqa: E402
from kick_ros.core.errors import (KickError, OptimizerSettingsError, ParameterError,  # noqa: E402
                                  PlanError)
from kick_ros.core.params import load_params  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.nodes import monitor_node, optimizer_node, playback_node, sim_node  # noqa: E402
from kick_ros.nodes.common import ParamSpec, ros_arguments_error  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
DEFAULT_PLAN = ROOT / "kick_ros" / "data" / "default_plan.yaml"
BIN = Path(sys.executable).parent
MISSING_FILE = "/nonexistent/kick_ros/missing.yaml"


# ----------------------------------------------------------------------------- the nodes
@dataclass(frozen=True)
class NodeUnderTest:
    name: str                       # ROS node name (and params file block)
    cls: type
    specs: tuple[ParamSpec, ...]
    config: str | None              # its config/*.yaml
    base: Callable[[Path], dict]    # overrides that make the rest of the config valid


def _playback_base(tmp: Path) -> dict:
    return {"bag": str(_tiny_bag(tmp))}


NODES = (
    NodeUnderTest("monitor", monitor_node.MonitorNode, monitor_node.PARAMS, "monitor.yaml",
                  lambda tmp: {}),
    NodeUnderTest("sim_node", sim_node.SimNode, sim_node.PARAMS, "sim_node.yaml",
                  lambda tmp: {}),
    NodeUnderTest("optimizer", optimizer_node.OptimizerNode, optimizer_node.PARAMS,
                  "optimizer_node.yaml", lambda tmp: {"plan_file": str(DEFAULT_PLAN)}),
    NodeUnderTest("playback", playback_node.PlaybackNode, playback_node.PARAMS, None,
                  _playback_base),
)

_bag_cache: dict[Path, Path] = {}


def _tiny_bag(tmp: Path) -> Path:
    """A valid one-message bag for playback's ``bag`` parameter."""
    if tmp in _bag_cache:
        return _bag_cache[tmp]
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from kick_ros.bag import BagWriter, QosProfile

    path = tmp / "tiny_bag"
    with BagWriter(path) as bag:
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock", offered_qos=[QosProfile()])
        bag.write("/clock", bytes(serialize_message(Clock())), log_time_ns=1)
    _bag_cache[tmp] = path
    return path


# ----------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class Case:
    what: str          # "wrong type", "out of range", "no value", "unknown key", ...
    param: str         # the name the error must carry
    value: Any
    needle: str        # a piece of the expected message


def _other_type(spec: ParamSpec) -> list[Any]:
    """Values of every other parameter type."""
    kind = spec.kind
    if spec.is_array:
        scalar = {float: 1.0, int: 1, str: "monitor", bool: True}[kind]
        wrong = [["a", "b", "c"], [True, False, True]] if kind is not str else [[1.0, 2.0]]
        return [scalar, *wrong]
    return {float: ["0.5", True, [0.5]], int: [1.5, "1", True, [1]],
            bool: [1, "true", 0.0], str: [1.0, True, ["a"]]}[kind]


def cases_for(spec: ParamSpec) -> list[Case]:
    """Every bad value for one parameter (see the module docstring)."""
    name = spec.name
    out = [Case("wrong type", name, v, "expected") for v in _other_type(spec)]
    out.append(Case("no value", name, None, "expected"))
    kind = spec.kind
    if spec.range is not None and kind in (float, int):
        lo, hi = spec.range
        step = 1 if kind is int else max(1e-9, 1e-6 * (hi - lo))
        lows = [lo] if spec.low_open else [lo - step]
        if kind is float and not spec.low_open and lo - step < lo:
            lows.append(-math.inf)
        for v in [*lows, hi + step]:
            v = kind(v) if math.isfinite(v) else v
            value = [v] * (spec.length or 3) if spec.is_array else v
            out.append(Case("out of range", name, value,
                            "must be finite" if not math.isfinite(v) else "is outside"))
        if spec.is_array:
            good = spec.coerce(spec.default)
            one_bad = list(good)
            one_bad[-1] = kind(hi + step)
            out.append(Case("out of range (one element)", name, one_bad, f"[{len(good) - 1}]"))
    if kind is float and not spec.is_array:
        out += [Case("out of range", name, math.nan, "must be finite"),
                Case("out of range", name, math.inf, "must be finite")]
    if spec.is_array:
        out.append(Case("no value (empty list)", name, [], "expected"))
        if spec.length is not None:
            good = list(spec.coerce(spec.default))
            out.append(Case("wrong length", name, good + good[:1],
                            f"expected {spec.length} values"))
    if spec.choices:
        out.append(Case("not a choice", name, "bogus", "expected one of"))
    if kind is str and not spec.is_array and (name.endswith("_file") and name != "output_file"
                                             or name == "bag"):
        out.append(Case("file does not exist", name, MISSING_FILE, ""))
    return out


def unknown_case(node: NodeUnderTest) -> Case:
    spec = node.specs[0]
    return Case("unknown key", spec.name + "_typo", spec.default, "unknown to node")


def _all_node_cases() -> list[tuple[NodeUnderTest, Case]]:
    out = []
    for node in NODES:
        for spec in node.specs:
            out += [(node, c) for c in cases_for(spec)]
        out.append((node, unknown_case(node)))
    return out


NODE_CASES = _all_node_cases()


def _case_id(item) -> str:
    node, case = item
    return f"{node.name}-{case.param}-{case.what.replace(' ', '_')}-{case.value!r}"[:90]


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def ctx():
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    yield context
    rclpy.try_shutdown(context=context)


class EntitySpy:
    """Notes the publishers, subscriptions and timers nodes create (calls go through)."""

    IGNORED_TOPICS = {"/parameter_events", "/clock"}   # rclpy's own (TimeSource: /clock)

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.created: list[str] = []
        for method in ("create_publisher", "create_subscription", "create_timer"):
            original = getattr(Node, method)

            def spy(node_self, *args, __original=original, __method=method, **kwargs):
                topic = kwargs.get("topic", args[1] if len(args) > 1 else None)
                if __method == "create_timer" or topic not in self.IGNORED_TOPICS:
                    self.created.append(f"{__method}({topic if __method != 'create_timer' else ''})")
                return __original(node_self, *args, **kwargs)

            monkeypatch.setattr(Node, method, spy)


def build_and_configure(node: NodeUnderTest, overrides: dict, ctx: Context, *,
                        use_global_arguments: bool = True) -> tuple[str | None, Any]:
    """Build the node (and configure it if lifecycle); the error text, or None if it
    came up. Returns (error, node or None)."""
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    try:
        n = node.cls(context=ctx, parameter_overrides=params,
                     use_global_arguments=use_global_arguments)
    except KickError as exc:
        return str(exc), None
    if isinstance(n, LifecycleNode):
        if n.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            assert n._state_machine.current_state[0] == State.PRIMARY_STATE_UNCONFIGURED
            return "configure failed", n
    return None, n


def error_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if "[ERROR]" in ln or "[FATAL]" in ln]


def check_failure(node: NodeUnderTest, case: Case, error: str | None, built: Any,
                  stderr: str, spy: EntitySpy) -> None:
    """The one-line error naming the parameter, and nothing half-built."""
    assert error is not None, f"{node.name} accepted {case.param} = {case.value!r}"
    if built is not None:                              # a lifecycle node: the log has it
        lines = error_lines(stderr)
        assert len(lines) == 1, lines
        text = lines[0]
    else:
        text = error
        assert error_lines(stderr) == [], stderr
    assert "\n" not in text
    assert re.search(rf"\b{re.escape(case.param)}\b", text), text
    assert case.needle in text, text
    assert spy.created == [], f"created before failing: {spy.created}"
    if built is not None:
        built.destroy_node()


# ----------------------------------------------------------------------------- node parameters
def test_every_parameter_of_every_node_has_cases():
    names = {(n.name, s.name) for n in NODES for s in n.specs}
    covered = {(n.name, c.param) for n, c in NODE_CASES}
    assert names <= covered
    counts = {n.name: sum(1 for m, _ in NODE_CASES if m is n) for n in NODES}
    print(f"\nnode parameter cases: {len(NODE_CASES)} ({counts}); parameters: {len(names)}")
    assert all(len(cases_for(s)) >= 4 for n in NODES for s in n.specs)


@pytest.mark.parametrize("item", [pytest.param(i, id=_case_id(i)) for i in NODE_CASES])
def test_bad_node_parameter(item, ctx, tmp_path_factory, monkeypatch, capfd):
    node, case = item
    tmp = tmp_path_factory.getbasetemp()
    overrides = {**node.base(tmp), case.param: case.value}
    capfd.readouterr()
    spy = EntitySpy(monkeypatch)
    error, built = build_and_configure(node, overrides, ctx, use_global_arguments=False)
    check_failure(node, case, error, built, capfd.readouterr().err, spy)


@pytest.mark.parametrize("node", [n for n in NODES if n.name != "sim_node"],
                         ids=lambda n: n.name)
def test_the_valid_configuration_comes_up(node, ctx, tmp_path_factory):
    # The other side of every case above: the same node with valid values starts.
    # (sim_node's configure compiles its kernels: tests of sim_node cover it.)
    error, built = build_and_configure(node, node.base(tmp_path_factory.getbasetemp()), ctx,
                                       use_global_arguments=False)
    assert error is None, error
    built.destroy_node()


# ----------------------------------------------------------------------------- params files
def _yaml_literal(value: Any) -> str:
    if value is None:
        return ""
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def params_file_cases() -> list[tuple[NodeUnderTest, str, Case]]:
    """(node, key, case) for each key of each node's config file."""
    out = []
    for node in NODES:
        if node.config is None:
            continue
        doc = yaml.safe_load((CONFIG / node.config).read_text())
        keys = list(doc[node.name]["ros__parameters"])
        specs = {s.name: s for s in node.specs}
        for key in keys:
            if key not in specs:
                continue                              # use_sim_time: rclpy's own
            spec = specs[key]
            wrong = {float: "abc", int: "abc", bool: "abc", str: 1.5}[spec.kind]
            if spec.is_array:
                wrong = "abc" if spec.kind is not str else 1.5
            out.append((node, key, Case("wrong type", key, wrong, "expected")))
            out.append((node, key, Case("no value", key, None, "No value")))
            bad = [c for c in cases_for(spec) if c.what.startswith("out of range")
                   and not (isinstance(c.value, float) and math.isnan(c.value))]
            if bad:
                out.append((node, key, bad[0]))
        out.append((node, "typo", Case("unknown key", keys[0] + "_typo", 1.0, "unknown to node")))
    return out


PARAMS_FILE_CASES = params_file_cases()


def _edit_params_file(node: NodeUnderTest, key: str, case: Case, path: Path) -> None:
    lines = (CONFIG / node.config).read_text().splitlines()
    out = []
    for line in lines:
        m = re.match(rf"^(\s+){re.escape(key)}:(\s|$)", line)
        if m and case.what != "unknown key":
            line = f"{m.group(1)}{key}: {_yaml_literal(case.value)}".rstrip()
        out.append(line)
        if case.what == "unknown key" and re.match(r"^\s+ros__parameters:", line):
            out.append(f"    {case.param}: {_yaml_literal(case.value)}")
    path.write_text("\n".join(out) + "\n")


@pytest.mark.parametrize("node, key, case", PARAMS_FILE_CASES,
                         ids=[f"{n.name}-{k}-{c.what.replace(' ', '_')}"
                              for n, k, c in PARAMS_FILE_CASES])
def test_bad_params_file(node, key, case, tmp_path, monkeypatch, capfd):
    path = tmp_path / node.config
    _edit_params_file(node, key, case, path)
    args = ["--ros-args", "--params-file", str(path)]
    base = node.base(tmp_path)
    for name, value in base.items():
        if name != key:
            args += ["-p", f"{name}:={value}"]
    context = Context()
    capfd.readouterr()
    try:
        try:
            rclpy.init(context=context, args=args, domain_id=DOMAIN_ID)
        except Exception as exc:                       # rcl refuses the file itself
            text = ros_arguments_error(exc)
            assert "\n" not in text and re.search(rf"\b{re.escape(case.param)}\b", text), text
            assert case.needle in text, text
            return
        spy = EntitySpy(monkeypatch)
        error, built = build_and_configure(node, {}, context)
        check_failure(node, case, error, built, capfd.readouterr().err, spy)
    finally:
        rclpy.try_shutdown(context=context)


def test_the_config_files_as_shipped_configure(tmp_path):
    # Control for the cases above: the unmodified files configure (optimizer: with a plan
    # file so that it does not optimise; sim_node: see test_the_valid_configuration...).
    for node in NODES:
        if node.config is None or node.name == "sim_node":
            continue
        args = ["--ros-args", "--params-file", str(CONFIG / node.config)]
        args += [a for k, v in node.base(tmp_path).items() for a in ("-p", f"{k}:={v}")]
        context = Context()
        rclpy.init(context=context, args=args, domain_id=DOMAIN_ID)
        try:
            error, built = build_and_configure(node, {}, context)
            assert error is None, f"{node.name}: {error}"
            built.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)


# ----------------------------------------------------------------------------- data files
def _mutations(value: Any, *, positive: bool) -> list[tuple[str, Any]]:
    """Generic wrong values of a YAML field: wrong type, out of range, no value."""
    out: list[tuple[str, Any]] = [("no value", None)]
    if isinstance(value, bool):
        return out + [("wrong type", "abc")]
    if isinstance(value, (int, float)):
        kind = type(value)
        out += [("wrong type", "abc"), ("wrong type", [value]), ("out of range", kind(-1))]
        if kind is float:
            out.append(("out of range", math.nan))
        if positive:
            out.append(("out of range", kind(0)))
        return out
    if isinstance(value, list):
        out += [("wrong type", "abc"), ("wrong type", 1.0)]
        if value and all(isinstance(v, (int, float)) for v in value):
            out += [("wrong length", value + value[:1]), ("wrong type", ["a"] * len(value))]
            if positive:
                out.append(("out of range", [-1.0] * len(value)))
        return out
    return out + [("wrong type", 1.0)]


#: Robot fields that may be 0 (the others must be > 0).
NON_NEGATIVE_ROBOT_FIELDS = {"friction_coefficient"}


def robot_cases() -> list[tuple[str, str, Any]]:
    doc = yaml.safe_load((CONFIG / "robot.yaml").read_text())
    block = doc["/**"]["ros__parameters"]["robot"]
    out = []
    for key, value in block.items():
        for what, bad in _mutations(value, positive=key not in NON_NEGATIVE_ROBOT_FIELDS):
            if value == [] and what in ("wrong length", "out of range"):
                continue
            out.append((key, what, bad))
        if value == []:                               # optional lists: 4 values or none
            out += [(key, "wrong length", [0.1, 0.1]), (key, "out of range", [-0.1] * 4)]
    out.append(("lengths_mm", "unknown key", [0.07, 0.3, 0.3, 0.2]))
    return out


ROBOT_CASES = robot_cases()


@pytest.mark.parametrize("key, what, value", ROBOT_CASES,
                         ids=[f"{k}-{w.replace(' ', '_')}-{v!r}"[:60] for k, w, v in ROBOT_CASES])
def test_bad_robot_file(key, what, value, tmp_path):
    doc = yaml.safe_load((CONFIG / "robot.yaml").read_text())
    block = doc["/**"]["ros__parameters"]["robot"]
    block[key] = value
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError) as err:
        load_params(path)
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"robot.{key}"), text


#: Out-of-range values the generic mutations miss: C in [0, 1], N >= 3, rho >= 1.
PRESET_OUT_OF_RANGE = {"crossover_rate": 1.5, "population_size": 2, "rho": 0.5}


def preset_cases() -> list[tuple[str, str, str, Any]]:
    doc = yaml.safe_load((CONFIG / "optimizer.yaml").read_text())
    presets = doc["optimizer"]["ros__parameters"]["presets"]
    out = []
    for preset, settings in presets.items():
        for key, value in settings.items():
            positive = key not in ("coef_range_nm", "phi0_low_rad", "phi0_high_rad",
                                   "crossover_rate")
            for what, bad in _mutations(value, positive=positive):
                if key == "coef_range_nm" and what == "wrong length":
                    continue
                out.append((preset, key, what, bad))
            if key in PRESET_OUT_OF_RANGE:
                out.append((preset, key, "out of range", PRESET_OUT_OF_RANGE[key]))
            if isinstance(value, list) and len(value) == 2:
                out.append((preset, key, "out of range (low > high)", value[::-1]))
        out.append((preset, "generation", "unknown key", 10))
    return out


PRESET_CASES = preset_cases()


@pytest.mark.parametrize("preset, key, what, value", PRESET_CASES,
                         ids=[f"{p}-{k}-{w.replace(' ', '_')}-{v!r}"[:70]
                              for p, k, w, v in PRESET_CASES])
def test_bad_presets_file(preset, key, what, value, tmp_path):
    doc = yaml.safe_load((CONFIG / "optimizer.yaml").read_text())
    doc["optimizer"]["ros__parameters"]["presets"][preset][key] = value
    path = tmp_path / "optimizer.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(OptimizerSettingsError) as err:
        load_presets(path)
    text = str(err.value)
    assert "\n" not in text and f"presets.{preset}.{key}" in text, text


def plan_cases() -> list[tuple[str, str, Any]]:
    doc = yaml.safe_load(DEFAULT_PLAN.read_text())
    out = []
    for key in ("t_f", "phi0", "a"):
        out += [(key, "missing", "<delete>"), (key, "misspelt", "<rename>")]
        out += [(key, what, bad) for what, bad in _mutations(doc[key], positive=key == "t_f")
                if not (key == "a" and what == "wrong length")]
    out += [("phi0", "out of range (bound 19)", [2.0, -0.6, 0.6]),
            ("phi0", "out of range (bound 19)", [1.2, 0.3, 0.6]),
            ("a", "no rows", []), ("a", "wrong length (row)", [[1.0, 0.0]] * 3),
            ("a", "wrong type (row element)", [[1.0, "x", 0.0]])]
    return out


PLAN_CASES = plan_cases()


@pytest.mark.parametrize("key, what, value", PLAN_CASES,
                         ids=[f"{k}-{w.replace(' ', '_')}-{v!r}"[:60] for k, w, v in PLAN_CASES])
def test_bad_plan_file(key, what, value, tmp_path):
    doc = yaml.safe_load(DEFAULT_PLAN.read_text())
    if value == "<delete>":
        del doc[key]
    elif value == "<rename>":
        doc[key + "x"] = doc.pop(key)
    else:
        doc[key] = value
    path = tmp_path / "plan.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(PlanError) as err:
        load_plan(path)
    text = str(err.value)
    assert "\n" not in text and text.startswith(key), text


def test_unknown_plan_keys_are_extras_by_the_format():
    # model.md: "Extra keys (case, score, seed, robot parameters, provenance) may follow."
    # So an unknown key is kept, not refused; only the three required ones are checked.
    plan = load_plan(DEFAULT_PLAN)
    assert {"case", "note"} <= set(plan.extra)


def test_case_counts():
    total = len(NODE_CASES) + len(PARAMS_FILE_CASES) + len(ROBOT_CASES) + len(PRESET_CASES) \
        + len(PLAN_CASES) + len(EXECUTABLE_CASES)
    print(f"\nbad configuration cases: node parameters {len(NODE_CASES)}, params files "
          f"{len(PARAMS_FILE_CASES)}, robot.yaml {len(ROBOT_CASES)}, presets "
          f"{len(PRESET_CASES)}, plan {len(PLAN_CASES)}, executables {len(EXECUTABLE_CASES)}: "
          f"{total}")
    assert total > 300


# ----------------------------------------------------------------------------- executables
EXECUTABLE_CASES = [
    ("monitor", ["-p", "alpha_n2m2s:=-1.0"], "alpha_n2m2s"),
    ("monitor", ["-p", "alpha_n2m2s:="], "alpha_n2m2s"),
    ("monitor", ["--params-file", "<null alpha_n2m2s>"], "alpha_n2m2s"),
    ("sim_node", ["-p", "real_time_factor:=fast"], "real_time_factor"),
    ("optimizer", ["-p", "control_rate_hz:=0.0"], "control_rate_hz"),
    ("playback", ["-p", "rate:=-2.0"], "rate"),
]


@pytest.mark.parametrize("exe, args, param", EXECUTABLE_CASES,
                         ids=[f"{e}-{p}-{i}" for i, (e, _, p) in enumerate(EXECUTABLE_CASES)])
def test_executable_exits_with_one_line_naming_the_parameter(exe, args, param, tmp_path):
    if "<null alpha_n2m2s>" in args:
        path = tmp_path / "monitor.yaml"
        path.write_text("monitor:\n  ros__parameters:\n    budget_tolerance: 0.1\n"
                        "    alpha_n2m2s:\n")
        args = ["--params-file", str(path)]
    proc = subprocess.run([str(BIN / exe), "--ros-args", *args], capture_output=True, text=True,
                          timeout=60, env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)})
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    naming = [ln for ln in proc.stderr.splitlines() if re.search(rf"\b{param}\b", ln)]
    assert len(naming) == 1, proc.stderr
