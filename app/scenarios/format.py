"""Scenario files: a documented JSON format, validation, loading and the built-ins.

The target program a scenario describes is evaluated by :mod:`.program`.

A scenario says what to ask of the robot over time, independent of the solver. It is
one JSON object (see ``app/scenarios/README.md`` for a worked example)::

    {
      "name": "reach-return",                 # required, str
      "description": "…",                      # optional, str
      "duration": 12.0,                        # required, [s] > 0
      "settings": {"ee_enabled": false},       # optional: PlannerSettings fields except
                                               #   "solver" (solver-independent overrides)
      "initial_joints_deg": [10, -50, …],      # optional: n angles [deg], or the string
                                               #   "singular_path" (the committed path's
                                               #   start); default: the robot's home
      "joint_ranges": [                        # optional: range changes at times
        {"t": 1.0, "joint": "joint4", "range_deg": [0, 118]},
        {"t": 9.0, "joint": "joint4", "range_deg": "urdf"}   # back to the URDF limits
      ],
      "obstacle": {"center": [3, 1.5, 0.5], "radius": 0.25}, # optional, world [m]
      "segments": [                            # required: the target program
        {"t": [0, 4], "kind": "line", "to": [-0.2, 0, 0.1]},
        {"t": [4, 6], "kind": "hold"},
        …
      ]
    }

Segments run in time order and may not overlap; between and after segments the
targets hold. Each segment starts from where the previous one left the targets.
Kinds (positions in [m] relative to the *initial* end-effector position, angles in
[deg], axes are world vectors):

- ``hold``: targets unchanged.
- ``line``: end-effector target moves to ``to`` (relative to the initial position)
  with a smooth (cosine) velocity profile over the segment.
- ``circle``: a circle through the segment's start for the whole segment,
  ``radius``, ``period`` [s] (at full speed), plane normal ``axis`` (default
  ``[0, 0, 1]``), initial direction of travel ``start_direction`` (default
  ``[0, 1, 0]``); the angular speed ramps in and out over ``ramp`` [s] (default 1).
- ``base_rotation``: base-attitude target turned by ``angle_deg`` about ``axis`` with a
  smooth profile (end-effector target held).
- ``singular_path``: the committed target line into the default robot's algorithmic
  singularity (``urdf/space_robot/algorithmic_singularity.json``), from the segment's
  start, for the segment's duration; use ``"initial_joints_deg": "singular_path"``.
- ``wander``: a seeded smooth random walk around the segment's start: per axis a sum
  of ``components`` (default 3) sinusoids with amplitudes summing to ``amplitude``
  (a number or one per axis) and periods in ``[period_min, period_max]`` [s]
  (default 3 … 8), faded in and out over ``ramp`` [s] (default 1); ``seed`` (int).

Every field is checked; a bad one raises :class:`ScenarioError` naming the file and
the field, e.g. ``scenario 'x.json': segments[2].kind: unknown kind 'spiral' (expected
one of …)``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from space_teleop.planner.errors import InvalidSetting
from space_teleop.planner.types import PlannerSettings, check_setting

from ..errors import AppError, check_regular_file
from .checks import Checker as _Checker
from .checks import ScenarioError

SCENARIO_DIR = Path(__file__).parent  # the built-ins live next to this module

# Built-in scenarios, in the order: name -> file in SCENARIO_DIR.
BUILTIN: tuple[str, ...] = (
    "reach-return",
    "circle",
    "joint-limits",
    "singularity",
    "base-reorientation",
    "clearance-wander",
)

SEGMENT_KINDS = ("hold", "line", "circle", "base_rotation", "singular_path", "wander")

_TOP_FIELDS = {
    "name",
    "description",
    "robot",
    "reference_reach",
    "reference_base_coupling",
    "robots",
    "duration",
    "settings",
    "initial_joints_deg",
    "joint_ranges",
    "obstacle",
    "segments",
}
_SEGMENT_FIELDS: dict[str, set[str]] = {
    "hold": set(),
    "line": {"to"},
    "circle": {"radius", "period", "axis", "start_direction", "ramp"},
    "base_rotation": {"axis", "angle_deg"},
    "singular_path": set(),
    "wander": {"seed", "amplitude", "components", "period_min", "period_max", "ramp"},
}
_SETTING_FIELDS = {f.name: f for f in dataclasses.fields(PlannerSettings) if f.name != "solver"}
_VARIANT_FIELDS = {"initial_joints_deg", "joint_ranges"}  # what "robots": {key: {…}} may set
ALL_JOINTS = "*"  # joint_ranges[].joint: every bounded arm joint
INITIAL_KINDS = ("singular_path", "near_body")  # initial_joints_deg computed for the robot


@dataclasses.dataclass(frozen=True)
class Segment:
    """One piece of the target program, active for ``t0 ≤ t < t1`` [s]."""

    kind: str
    t0: float
    t1: float
    params: dict[str, Any]


@dataclasses.dataclass(frozen=True)
class JointRangeChange:
    t: float  # [s]
    joint: str  # a joint name, or ALL_JOINTS
    range_rad: tuple[float, float] | None  # None: back to the URDF limits
    from_home: bool = False  # range_rad is relative to the joint's home value


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the file format)."""

    name: str
    description: str
    duration: float  # [s]
    settings: dict[str, Any]
    initial_joints_deg: tuple[float, ...] | str | None
    joint_ranges: tuple[JointRangeChange, ...]
    obstacle: tuple[tuple[float, float, float], float] | None  # (center [m], radius [m])
    segments: tuple[Segment, ...]
    source: str  # file the scenario came from (for messages)
    robot: str | None = None  # the robot (key) this scenario is written for; None: any
    reference_reach: float | None = None  # [m] arm reach its lengths are written for
    reference_base_coupling: float | None = None  # σ₁(J_b) its base angles are written for
    # robot key -> (initial_joints_deg, joint_ranges) used on that robot instead
    variants: dict[str, tuple[Any, tuple[JointRangeChange, ...] | None]] = dataclasses.field(
        default_factory=dict
    )

    def planner_settings(self, solver: str) -> PlannerSettings:
        return dataclasses.replace(PlannerSettings(solver=solver), **self.settings)


# ----------------------------------------------------------------------------- loading


def builtin_path(name: str) -> Path:
    return SCENARIO_DIR / f"{name}.json"


def resolve(name_or_file: str) -> Path:
    """A built-in name (or its number 1…6) or a path to a scenario file."""
    if name_or_file in BUILTIN:
        return builtin_path(name_or_file)
    if name_or_file.isdigit() and 1 <= int(name_or_file) <= len(BUILTIN):
        return builtin_path(BUILTIN[int(name_or_file) - 1])
    path = Path(name_or_file)
    if not path.exists():
        raise ScenarioError(
            f"scenario '{name_or_file}': no such file, and not a built-in scenario "
            f"(built-ins: {', '.join(BUILTIN)})"
        )
    return path


def load_scenario(name_or_file: str) -> Scenario:
    """Load and validate a built-in scenario or a scenario file."""
    path = resolve(name_or_file)
    try:
        check_regular_file(path, "scenario")
        text = path.read_text(encoding="utf-8")
    except AppError as exc:
        raise ScenarioError(str(exc)) from None
    except OSError as exc:
        raise ScenarioError(f"scenario '{path}': cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario '{path}': not UTF-8 text ({exc.reason})") from None
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            f"scenario '{path.name}': not valid JSON (line {exc.lineno}, column {exc.colno}: "
            f"{exc.msg})"
        ) from None
    return parse_scenario(raw, source=path.name)


def load_builtins() -> list[Scenario]:
    return [load_scenario(name) for name in BUILTIN]


# ----------------------------------------------------------------------------- validation


def parse_scenario(raw: Any, source: str = "<scenario>") -> Scenario:
    """Validate a decoded scenario object; raise :class:`ScenarioError` naming the field."""
    c = _Checker(source)
    if not isinstance(raw, dict):
        raise ScenarioError(f"scenario '{source}': expected a JSON object at the top level")
    c.keys(raw, "", _TOP_FIELDS, {"name", "duration", "segments"})
    name = raw["name"]
    if not isinstance(name, str) or not name.strip():
        raise c.fail("name", f"expected a non-empty string, got {name!r}")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise c.fail("description", f"expected a string, got {description!r}")
    duration = c.number(raw["duration"], "duration", positive=True)

    if not isinstance(raw.get("settings", {}), dict):
        raise c.fail("settings", "expected an object of PlannerSettings fields")
    settings = dict(raw.get("settings", {}))
    for key, value in settings.items():
        if key == "solver":
            raise c.fail("settings.solver", "the solver is chosen per run (--algorithm)")
        if key not in _SETTING_FIELDS:
            raise c.fail(
                f"settings.{key}",
                f"unknown planner setting (expected one of {', '.join(sorted(_SETTING_FIELDS))})",
            )
        default = getattr(PlannerSettings(), key)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise c.fail(f"settings.{key}", f"expected true or false, got {value!r}")
        else:
            settings[key] = c.number(value, f"settings.{key}", min_=0.0)
            try:
                check_setting(key, settings[key])
            except InvalidSetting as exc:
                raise c.fail(f"settings.{key}", str(exc)) from None

    init = _parse_initial(c, raw.get("initial_joints_deg"), "initial_joints_deg")
    changes = _parse_ranges(c, raw.get("joint_ranges", []), "joint_ranges")
    robot = raw.get("robot")
    if robot is not None and (not isinstance(robot, str) or not robot.strip()):
        raise c.fail("robot", f"expected a robot's name, got {robot!r}")
    reach = raw.get("reference_reach")
    if reach is not None:
        reach = c.number(reach, "reference_reach", positive=True)
    coupling = raw.get("reference_base_coupling")
    if coupling is not None:
        coupling = c.number(coupling, "reference_base_coupling", positive=True)
    variants_raw = raw.get("robots", {})
    if not isinstance(variants_raw, dict):
        raise c.fail("robots", "expected an object: robot name -> fields used on that robot")
    variants = {}
    for key, fields in variants_raw.items():
        where = f"robots.{key}"
        c.keys(fields, where, _VARIANT_FIELDS, set())
        v_init = _parse_initial(c, fields.get("initial_joints_deg"), f"{where}.initial_joints_deg")
        v_ranges = None
        if "joint_ranges" in fields:
            v_ranges = _parse_ranges(c, fields["joint_ranges"], f"{where}.joint_ranges")
        variants[key] = (v_init, v_ranges)

    obstacle = None
    if "obstacle" in raw:
        ob = c.keys(raw["obstacle"], "obstacle", {"center", "radius"}, {"center", "radius"})
        center = c.vector(ob["center"], "obstacle.center")
        radius = c.number(ob["radius"], "obstacle.radius", positive=True)
        obstacle = (tuple(float(x) for x in center), radius)

    segs_raw = raw["segments"]
    if not isinstance(segs_raw, list) or not segs_raw:
        raise c.fail("segments", "expected a non-empty list of segments")
    segments: list[Segment] = []
    for i, seg in enumerate(segs_raw):
        segments.append(_parse_segment(c, seg, f"segments[{i}]"))
    for i in range(1, len(segments)):
        if segments[i].t0 < segments[i - 1].t1 - 1e-12:
            raise c.fail(
                f"segments[{i}].t",
                f"starts at {segments[i].t0:g} s, before segments[{i - 1}] ends "
                f"({segments[i - 1].t1:g} s): segments must be in order and not overlap",
            )
    return Scenario(
        name=name,
        description=description,
        duration=duration,
        settings=settings,
        initial_joints_deg=init,
        joint_ranges=tuple(changes),
        obstacle=obstacle,
        segments=tuple(segments),
        source=source,
        robot=robot,
        reference_reach=reach,
        reference_base_coupling=coupling,
        variants=variants,
    )


def _parse_initial(c: _Checker, init: Any, where: str) -> tuple[float, ...] | str | None:
    if init is None or init in INITIAL_KINDS:
        return init
    if not isinstance(init, list) or not init:
        raise c.fail(
            where, f"expected a list of angles, 'singular_path' or 'near_body', got {init!r}"
        )
    return tuple(c.number(v, f"{where}[{i}]") for i, v in enumerate(init))


def _parse_ranges(c: _Checker, ranges: Any, where_list: str) -> tuple[JointRangeChange, ...]:
    if not isinstance(ranges, list):
        raise c.fail(where_list, "expected a list")
    changes = []
    for i, item in enumerate(ranges):
        where = f"{where_list}[{i}]"
        relative = isinstance(item, dict) and "range_from_home_deg" in item
        key = "range_from_home_deg" if relative else "range_deg"
        c.keys(item, where, {"t", "joint", "range_deg", "range_from_home_deg"}, {"t", "joint", key})
        if relative and "range_deg" in item:
            raise c.fail(where, "give range_deg or range_from_home_deg, not both")
        t = c.number(item["t"], f"{where}.t", min_=0.0)
        if not isinstance(item["joint"], str):
            raise c.fail(f"{where}.joint", f"expected a joint name, got {item['joint']!r}")
        rng = item[key]
        if rng == "urdf" and not relative:
            value = None
        else:
            lo, hi = c.vector(rng, f"{where}.{key}", 2)
            if lo > hi:
                raise c.fail(f"{where}.{key}", f"reversed range [{lo:g}, {hi:g}]")
            if relative and not lo <= 0.0 <= hi:
                raise c.fail(f"{where}.{key}", f"[{lo:g}, {hi:g}] must contain 0 (the home)")
            value = (math.radians(lo), math.radians(hi))
        changes.append(JointRangeChange(t, item["joint"], value, relative))
    changes.sort(key=lambda ch: ch.t)
    return tuple(changes)


def _parse_segment(c: _Checker, seg: Any, where: str) -> Segment:
    if not isinstance(seg, dict):
        raise c.fail(where, f"expected an object, got {type(seg).__name__}")
    kind = seg.get("kind")
    if kind not in SEGMENT_KINDS:
        got = "missing" if kind is None else f"unknown kind {kind!r}"
        raise c.fail(f"{where}.kind", f"{got} (expected one of {', '.join(SEGMENT_KINDS)})")
    params_allowed = _SEGMENT_FIELDS[kind]
    c.keys(seg, where, {"t", "kind"} | params_allowed, {"t"})
    t = seg["t"]
    t0, t1 = c.vector(t, f"{where}.t", 2)
    if t0 < 0 or t1 <= t0:
        raise c.fail(f"{where}.t", f"expected [start, end] with 0 ≤ start < end, got {t}")
    p: dict[str, Any] = {}
    if kind == "line":
        if "to" not in seg:
            raise c.fail(f"{where}.to", "missing required field")
        p["to"] = c.vector(seg["to"], f"{where}.to")
    elif kind == "circle":
        for key in ("radius", "period"):
            if key not in seg:
                raise c.fail(f"{where}.{key}", "missing required field")
            p[key] = c.number(seg[key], f"{where}.{key}", positive=True)
        p["axis"] = c.vector(seg.get("axis", [0, 0, 1]), f"{where}.axis", unit=True)
        e1 = c.vector(seg.get("start_direction", [0, 1, 0]), f"{where}.start_direction", unit=True)
        e1 = e1 - p["axis"] * float(p["axis"] @ e1)
        if np.linalg.norm(e1) < 1e-6:
            raise c.fail(f"{where}.start_direction", "must not be parallel to axis")
        p["e1"] = e1 / np.linalg.norm(e1)
        p["e2"] = np.cross(p["e1"], p["axis"])  # the circle bends toward −e2
        p["ramp"] = c.number(seg.get("ramp", 1.0), f"{where}.ramp", min_=0.0)
        if 2 * p["ramp"] > t1 - t0:
            raise c.fail(f"{where}.ramp", "ramp in + ramp out is longer than the segment")
    elif kind == "base_rotation":
        for key in ("axis", "angle_deg"):
            if key not in seg:
                raise c.fail(f"{where}.{key}", "missing required field")
        p["axis"] = c.vector(seg["axis"], f"{where}.axis", unit=True)
        p["angle"] = math.radians(c.number(seg["angle_deg"], f"{where}.angle_deg"))
    elif kind == "wander":
        if "seed" not in seg:
            raise c.fail(f"{where}.seed", "missing required field")
        seed = seg["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise c.fail(f"{where}.seed", f"expected a non-negative integer, got {seed!r}")
        amp = seg.get("amplitude", 0.1)
        amplitude = (
            np.full(3, c.number(amp, f"{where}.amplitude", min_=0.0))
            if not isinstance(amp, list)
            else np.abs(c.vector(amp, f"{where}.amplitude"))
        )
        comps = seg.get("components", 3)
        if isinstance(comps, bool) or not isinstance(comps, int) or not 1 <= comps <= 10:
            raise c.fail(f"{where}.components", f"expected an integer 1…10, got {comps!r}")
        lo = c.number(seg.get("period_min", 3.0), f"{where}.period_min", positive=True)
        hi = c.number(seg.get("period_max", 8.0), f"{where}.period_max", positive=True)
        if lo > hi:
            raise c.fail(f"{where}.period_min", f"{lo:g} > period_max {hi:g}")
        ramp = c.number(seg.get("ramp", 1.0), f"{where}.ramp", min_=0.0)
        if 2 * ramp > t1 - t0:
            raise c.fail(f"{where}.ramp", "ramp in + ramp out is longer than the segment")
        rng = np.random.default_rng(seed)
        weights = rng.uniform(0.5, 1.0, size=(3, comps))
        p["amp"] = amplitude[:, None] * weights / weights.sum(axis=1, keepdims=True)  # (3, k)
        p["omega"] = 2 * np.pi / rng.uniform(lo, hi, size=(3, comps))  # [rad/s]
        p["phase"] = rng.uniform(0, 2 * np.pi, size=(3, comps))
        p["ramp"] = ramp
    return Segment(kind, float(t0), float(t1), p)
