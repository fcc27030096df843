"""A session's command log (``commands.json``): the start state and every command taken.

Written by a session recording (:mod:`.session_files`), read by ``simulate --replay``
(:mod:`.replay`). JSON with tagged values, so nothing in it is code (no pickle):
arrays ``{"array": [...], "shape": [...]}``, tuples, dicts, :class:`Targets`,
:class:`PlannerSettings` and snapshots by name; floats are written with ``repr``
precision (JSON's float syntax round-trips float64 exactly; ±inf as ``Infinity``).

Each command: ``tick`` (recording tick at whose start the loop applied it: what the
replay keys on), ``t_s`` (the loop's simulated time then), ``name`` and ``args`` (the
validated :class:`~..loop.messages.Command`), and for a command that came over a
simulated link ``origin``: its id, operator send time ``t_sent_s``, the uplink delay it
travelled with and the robot clock tick it was taken at.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from space_teleop.planner.types import PlannerSettings, Targets

from ..errors import AppError, check_regular_file
from ..loop.messages import QUEUE, Command, RobotSnapshot, Snapshot
from ..loop.record import LinkOrigin, RecordStart, TakenCommand

FORMAT = "space-teleop session commands"
VERSION = 1
MAX_BYTES = 512 * 1024 * 1024  # a command log larger than this is refused


class LogError(AppError):
    """A command log that cannot be replayed (the message names the file and why)."""


# ----------------------------------------------------------------------------- values


def encode(value: Any) -> Any:
    """``value`` as JSON-ready data (see the module for the tags)."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    if isinstance(value, np.ndarray):
        return {"array": value.reshape(-1).tolist(), "shape": list(value.shape),
                "dtype": str(value.dtype)}  # fmt: skip
    if isinstance(value, Targets):
        return {"targets": {f.name: encode(getattr(value, f.name)) for f in _fields(value)}}
    if isinstance(value, PlannerSettings):
        return {"settings": {f.name: encode(getattr(value, f.name)) for f in _fields(value)}}
    if isinstance(value, tuple):
        return {"tuple": [encode(v) for v in value]}
    if isinstance(value, list):
        return {"list": [encode(v) for v in value]}
    if isinstance(value, dict):
        return {"dict": [[encode(k), encode(v)] for k, v in value.items()]}
    raise AppError(f"a {type(value).__name__} cannot be written to a command log")


def _fields(value: Any) -> tuple[dataclasses.Field, ...]:
    return dataclasses.fields(value)


def decode(data: Any) -> Any:
    """The value :func:`encode` wrote (raises ValueError/TypeError/KeyError on bad data)."""
    if data is None or isinstance(data, bool | int | float | str):
        return data
    if not isinstance(data, dict) or len(data) not in (1, 3):
        raise ValueError(f"unexpected value {str(data)[:60]!r}")
    if "array" in data:
        dtype = np.dtype(data["dtype"])
        if dtype.kind not in "fiub":
            raise ValueError(f"array of dtype {dtype} not allowed")
        return np.array(data["array"], dtype=dtype).reshape([int(s) for s in data["shape"]])
    ((tag, inner),) = data.items()
    if tag == "tuple":
        return tuple(decode(v) for v in inner)
    if tag == "list":
        return [decode(v) for v in inner]
    if tag == "dict":
        return {decode(k): decode(v) for k, v in inner}
    if tag == "targets":
        return Targets(**{k: decode(v) for k, v in inner.items()})
    if tag == "settings":
        return PlannerSettings(**{k: decode(v) for k, v in inner.items()})
    raise ValueError(f"unknown tag {tag!r}")


# ----------------------------------------------------------------------------- snapshots

_SNAPSHOT_FIELDS = ("seq", "t", "q", "dtheta", "targets", "settings", "lower", "upper",
                    "paused", "momentum_residual", "error")  # fmt: skip


def encode_snapshot(snap: Snapshot) -> dict[str, Any]:
    """What a replay restores from (no result, teaching or notice: they do not feed back)."""
    data = {name: encode(getattr(snap, name)) for name in _SNAPSHOT_FIELDS}
    ghost = snap.ghost
    data["ghost"] = None if ghost is None else encode((ghost.solver, ghost.q, ghost.dtheta))
    return data


def decode_snapshot(data: dict[str, Any]) -> Snapshot:
    values = {name: decode(data[name]) for name in _SNAPSHOT_FIELDS}
    ghost = decode(data["ghost"])
    values["ghost"] = None if ghost is None else RobotSnapshot(ghost[0], ghost[1], ghost[2],
                                                               None, None)  # fmt: skip
    return Snapshot(result=None, teaching=None, notice=None, **values)


# ----------------------------------------------------------------------------- the log


class CommandLog(NamedTuple):
    """A command log as read back."""

    start: RecordStart
    commands: list[TakenCommand]
    ticks: int  # recording ticks to replay
    rows: int  # steps the recording has
    joint_names: tuple[str, ...]
    meta: dict[str, Any]  # the rest (robot spec, link, end reason): for the reader


def write_log(
    path: Path,
    start: RecordStart,
    commands: list[TakenCommand],
    ticks: int,
    rows: int,
    joint_names: tuple[str, ...],
    meta: dict[str, Any],
) -> None:
    motion = None
    if start.motion is not None:
        command, start_s, base = start.motion
        motion = {"name": command.name, "args": encode(command.args), "start_s": start_s,
                  "base": encode(base)}  # fmt: skip
    data = {
        "format": FORMAT,
        "version": VERSION,
        "joint_names": list(joint_names),
        "ticks": int(ticks),
        "rows": int(rows),
        "start": {
            "snapshot": encode_snapshot(start.snapshot),
            "motion": motion,
            "initial_targets": encode(start.initial_targets),
            "q0": encode(start.q0),
            "h0": encode(start.h0),
            "rate_hz": start.rate,
            "momentum_every": start.momentum_every,
            "teaching_every": start.teaching_every,
            "ghost_every": start.ghost_every,
            "constraint_names": list(start.constraint_names),
            "wall_time": start.wall_time,
        },
        "meta": meta,
        "commands": [_encode_taken(c) for c in commands],
    }
    path.write_text(json.dumps(data, indent=1) + "\n")


def _encode_taken(c: TakenCommand) -> dict[str, Any]:
    if c.command.name == "motion" and c.command.args[0] is not None:
        raise AppError("a scripted target motion (not a preset) cannot be recorded")
    origin = None if c.origin is None else c.origin._asdict()
    return {"tick": c.tick, "t_s": c.t_s, "name": c.command.name,
            "args": encode(c.command.args), "origin": origin}  # fmt: skip


def read_log(path: Path) -> CommandLog:
    """Read and check ``path`` (a ``commands.json``, or a session folder holding one);
    every problem is one :class:`LogError` naming the file."""
    path = Path(path)
    if path.is_dir():
        path = path / "commands.json"
    path = check_regular_file(path, "replay file")
    if path.stat().st_size > MAX_BYTES:
        raise LogError(f"replay file '{path}' is larger than {MAX_BYTES >> 20} MB")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LogError(f"replay file '{path}' is not a JSON command log ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise LogError(f"replay file '{path}' is not a space-teleop command log "
                       f"(no \"format\": \"{FORMAT}\")")  # fmt: skip
    if data.get("version") != VERSION:
        raise LogError(f"replay file '{path}': version {data.get('version')!r} "
                       f"(this program reads {VERSION})")  # fmt: skip
    where = "its start state"
    try:
        s = data["start"]
        motion = None
        if s["motion"] is not None:
            m = s["motion"]
            motion = (_command(m["name"], m["args"]), float(m["start_s"]), decode(m["base"]))
        start = RecordStart(
            snapshot=decode_snapshot(s["snapshot"]),
            motion=motion,
            initial_targets=decode(s["initial_targets"]),
            q0=decode(s["q0"]),
            h0=decode(s["h0"]),
            rate=float(s["rate_hz"]),
            momentum_every=int(s["momentum_every"]),
            teaching_every=int(s["teaching_every"]),
            ghost_every=int(s["ghost_every"]),
            constraint_names=tuple(str(n) for n in s["constraint_names"]),
            wall_time=float(s["wall_time"]),
        )
        ticks, rows = int(data["ticks"]), int(data["rows"])
        commands = []
        for i, c in enumerate(data["commands"]):
            where = f"command #{i}"
            origin = None if c["origin"] is None else LinkOrigin(**c["origin"])
            tick = int(c["tick"])
            if not 0 <= tick < max(ticks, 1) or (commands and tick < commands[-1].tick):
                raise ValueError(f"tick {tick} out of order or outside 0..{ticks - 1}")
            commands.append(TakenCommand(tick, float(c["t_s"]), _command(c["name"], c["args"]),
                                         origin))  # fmt: skip
        joint_names = tuple(str(n) for n in data["joint_names"])
        meta = data.get("meta") or {}
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise LogError(f"replay file '{path}': {where} is malformed "
                       f"({type(exc).__name__}: {exc})") from None  # fmt: skip
    if not (math.isfinite(start.rate) and start.rate > 0) or ticks < 0 or rows < 0:
        raise LogError(f"replay file '{path}': rate, ticks or rows out of range")
    return CommandLog(start, commands, ticks, rows, joint_names, meta)


def _command(name: Any, args: Any) -> Command:
    if name not in QUEUE:
        raise ValueError(f"unknown command {name!r}")
    decoded = decode(args)
    if not isinstance(decoded, tuple):
        raise ValueError(f"arguments of {name!r} are not a tuple")
    if name == "motion" and not (len(decoded) == 1 and decoded[0] is None):
        raise ValueError("a scripted target motion cannot be replayed")
    return Command(str(name), decoded)
