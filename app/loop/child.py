"""The loop process's own side: rebuild the robot, run the control loop, report back.

Started by :class:`~.process.LoopProcess` (spawned, so everything it needs travels as
picklable values: the robot's :class:`~space_teleop.planner.model.LoadSpec`, the
loop's keyword arguments, a command pipe and an output queue).
"""

from __future__ import annotations

import logging
import os
import signal
import time
from typing import Any

from space_teleop.planner.model import LoadSpec, RobotModel
from space_teleop.planner.robots import load as load_robot

from .control import ControlLoop
from .messages import Command
from .scheduler import try_realtime_priority

log = logging.getLogger(__name__)

STOP = Command("stop")
HANDOVER = Command("handover")  # stop and send the final snapshot (a faster loop takes over)
RESET_STATS = Command("reset_stats")
RECORD_STOP = Command("record_stop")  # end the session recording (its last chunk comes back)
# Command("record_start", (recording_id, limit_s)): record from the next tick, for at
# most limit_s [s] of robot time (None: no limit) (app/loop/record.py)


def load_spec(robot: RobotModel) -> LoadSpec:
    """How the loop process rebuilds ``robot`` (SRDF home, locks, mounting included)."""
    if robot.spec is not None:
        return robot.spec
    return LoadSpec(  # built by hand: the URDF, its end effector and package folders
        "urdf",
        (
            ("path", robot.urdf_path),
            ("ee_frame", robot.ee_frame),
            ("package_dirs", tuple(robot.package_dirs)),
        ),
    )


def child_main(
    spec: LoadSpec,
    loop_kwargs: dict[str, Any],
    commands: Any,
    out: Any,
    realtime: bool,
    snapshot_every: int,
    parent_pid: int,
    link_seed: int | None = None,
    link_dt: float | None = None,
    record_out: Any = None,
) -> None:
    """The loop process: build the loop, report ready, wait for ``go``, run, report.

    ``link_seed`` (not None): the robot's end of a simulated link
    (:class:`~..link.live.RobotLink`): commands come as ``link`` packets and are taken
    at their arrival tick, telemetry replaces the snapshots; ``link_dt`` [s] is the link
    clock's tick (the server's loop period: an interpreted loop at a lower rate advances
    it by several ticks per step). ``record_out``: a queue of its own for a session
    recording's chunks (not behind the snapshots; None: they go on ``out``).
    """
    # Ctrl-C reaches the whole process group, a service manager may signal every
    # process: the server decides and stops us (we also go when it is gone).
    for signum in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if realtime:  # first: the queue's feeder thread, started below, inherits the class
        try_realtime_priority()
    from space_teleop.planner.warmup import warm_up

    robot = load_robot(spec)  # the same robot as the parent's (SRDF home, locks, mounting)
    if loop_kwargs.get("planner_factory") is None:
        warm_up()  # compile or load the kernels now: the first tick runs at speed
    loop = ControlLoop(robot, **loop_kwargs)
    link = None
    if link_seed is not None:
        from ..link.robot_end import RobotLink

        link = RobotLink(loop, link_seed, link_dt)
    out.put(("ready", loop.snapshot))
    state = {"ticks": 0, "last_stats": time.perf_counter(), "why": ""}

    def emit_chunk(chunk: Any) -> None:
        if record_out is not None:
            record_out.put(chunk)
        else:
            out.put(("record", chunk))

    def parent_gone(why: str) -> None:
        state["why"] = why
        out.cancel_join_thread()  # nobody reads any more: never block the exit on it
        loop.request_stop()

    def handle(command: Any) -> None:
        if command == STOP:
            loop.request_stop()
        elif command == HANDOVER:
            state["why"] = "handover"
            loop.request_stop()
        elif command == RESET_STATS:
            loop.reset_stats()
        elif command.name == "record_start":
            recording_id, limit_s = command.args
            loop.start_recording(recording_id, emit_chunk, limit_s)
        elif command == RECORD_STOP:
            loop.stop_recording()
        elif link is not None and command.name == "link":
            link.receive(*command.args)
        else:
            try:
                loop.submit(command)  # validated in the parent
            except Exception as exc:  # report, go on
                log.warning("command %s rejected in the loop process: %s", command.name, exc)
                loop.post_notice("command", f"{type(exc).__name__}: {exc}")

    # Before "go": commands are queued for the first tick; "go" may carry a snapshot.
    while True:
        if os.getppid() != parent_pid:
            log.info("control loop process: the server went away before the start; exiting")
            out.cancel_join_thread()
            return
        try:
            if not commands.poll(0.05):
                continue
            command = commands.recv()
        except (EOFError, OSError):
            log.info("control loop process: the command pipe closed; exiting")
            out.cancel_join_thread()
            return
        if command == STOP:
            out.put(("stopped", None))
            return
        if command.name == "go":
            if command.args and command.args[0] is not None:
                loop.restore(command.args[0])
            if link is not None and len(command.args) > 1:
                link.start(*command.args[1:])
            break
        handle(command)
    if link is not None:
        link.before_tick()
        out.put(("telemetry", link.telemetry()))
    else:
        out.put(("snapshot", loop.snapshot))
    out.put(("stats", loop.stats()))

    def hook() -> None:
        if os.getppid() != parent_pid:  # re-parented: the server died
            parent_gone("the server process went away")
            return
        try:
            while commands.poll():
                handle(commands.recv())
                if loop._stop.is_set():
                    return
        except (EOFError, OSError):  # the server closed the pipe (or died)
            parent_gone("the command pipe closed")
            return
        state["ticks"] += 1
        if link is not None:  # telemetry of this tick, then the arrivals for the next
            link.after_tick()
            if state["ticks"] % snapshot_every == 0:
                out.put(("telemetry", link.telemetry()))
            link.before_tick()
        elif state["ticks"] % snapshot_every == 0:
            out.put(("snapshot", loop.snapshot))
        now = time.perf_counter()
        if now - state["last_stats"] > 0.25:
            state["last_stats"] = now
            out.put(("stats", loop.stats()))

    loop.run(hook, realtime=False)  # this thread has its class already (above)
    why = state["why"]
    if why and why != "handover":
        log.warning("control loop process: %s; exiting", why)
        logging.shutdown()
        os._exit(0)  # nobody to report to; the slow interpreter teardown is skipped too
    loop.stop_recording(why or "the loop process stopped")  # its last chunk, if recording
    out.put(("stats", loop.stats()))
    if link is not None:
        out.put(("telemetry", link.telemetry()))  # what it took, for the next child
    out.put(("final" if why == "handover" else "stopped", loop.snapshot))
    for queue in (out, record_out) if record_out is not None else (out,):
        queue.close()
        queue.join_thread()  # delivered; skip the interpreter's slow teardown (numba, pinocchio)
    logging.shutdown()
    os._exit(0)
