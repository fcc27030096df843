"""``space-teleop serve``: the browser sandbox (viser server + real-time control loop).

:class:`Sandbox` wires a control loop (planner + simulator at 1 kHz by default, in its
own process unless ``isolate=False``) to a viser server whose scene and panel
(:mod:`.panel`) are refreshed by a separate publisher thread (:mod:`.publisher`) at
30–60 Hz. It binds 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import signal
import sys
import time
from pathlib import Path
from types import FrameType

import viser

from space_teleop.planner.loader import default_robot
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import PlannerSettings

from ..errors import AppError, PortInUse
from ..link.model import LinkSettings
from ..link.options import add_link_options, link_given, link_settings
from ..loop.control import ControlLoop
from ..loop.process import MAX_RESTARTS, LoopProcess
from ..loop.robot import PlannerFactory
from ..loop.validation import solver_names
from ..options import add_algorithm_option, add_rate_option, add_robot_options, load_robot
from .inbound import InboundGate
from .net import check_port_free
from .panel import SandboxGui
from .record_panel import DEFAULT_LIMIT_S, DEFAULT_RUNS_DIR, MAX_LIMIT_S
from .roles import Roles
from .viser_internals import bounded_http_paths, remove_share_url_handlers

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
SWITCH_INTERVAL = 0.0005  # [s] GIL hand-over interval: keeps the loop thread's wake-up prompt
STOPPED_GRACE = 0.15  # [s] for the "Server stopped" status to reach the browsers
EXIT_LOOP_FAILED = 3  # exit status when the control loop died more often than allowed


class ServerStop(Exception):
    """Raised in the main thread by SIGTERM / SIGHUP: stop like Ctrl-C."""


def refuse_share_requests(server: viser.ViserServer) -> None:
    """Ignore the clients' "share URL" requests.

    viser answers a ``ShareUrlRequest`` from any browser by opening a tunnel through an
    external server, which would make a sandbox bound to 127.0.0.1 reachable from the
    internet. No client message may change who can connect, so both handlers go.
    """
    remove_share_url_handlers(server)

    def refused(*args: object, **kwargs: object) -> None:
        log.warning("share-URL request refused: the sandbox never opens a public tunnel")

    server.request_share_url = refused  # type: ignore[method-assign]


class Sandbox:
    """The whole interactive sandbox; ``start()`` / ``stop()`` (also a context manager)."""

    def __init__(
        self,
        robot: RobotModel | None = None,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        rate: float = 1000.0,
        publish_rate: float = 30.0,
        algorithm: str = "hybrid",
        view_only: bool = False,
        planner_factory: PlannerFactory | None = None,
        switch_interval: float | None = SWITCH_INTERVAL,
        realtime: bool = True,
        isolate: bool = True,
        fast_start: bool = False,
        max_restarts: int = MAX_RESTARTS,
        verbose: bool = False,
        link: LinkSettings | None = None,
        runs_dir: Path | None = None,
        record_limit_s: float = DEFAULT_LIMIT_S,
    ) -> None:
        if not (0 < publish_rate <= 120):
            raise AppError(f"publish rate must be in (0, 120] Hz, got {publish_rate}")
        if max_restarts < 0:
            raise AppError(f"max restarts must be ≥ 0, got {max_restarts}")
        if not (1.0 <= record_limit_s <= MAX_LIMIT_S):  # (a NaN fails too)
            raise AppError(f"record limit must be in [1, {MAX_LIMIT_S:g}] s, got {record_limit_s}")
        self.record_limit_s = float(record_limit_s)
        if not (0 <= port <= 65535):
            raise AppError(f"port must be in 0..65535, got {port}")
        self.robot = robot if robot is not None else default_robot()
        self.host = host
        self.requested_port = port
        self.publish_rate = publish_rate
        self.view_only = view_only
        self.verbose = verbose
        self.switch_interval = switch_interval
        self.realtime = realtime
        self.runs_dir = Path(DEFAULT_RUNS_DIR if runs_dir is None else runs_dir)
        names = solver_names()
        if names and algorithm not in names:
            raise AppError(f"unknown algorithm '{algorithm}' (known: {', '.join(names)})")
        settings = PlannerSettings(solver=algorithm)
        self.loop: ControlLoop | LoopProcess
        if link is not None:  # a simulated link (issue #15): app/link/live.py
            if not isolate:
                raise AppError("a simulated link needs the loop in its own process")
            from ..link.live import LinkedLoop

            self.loop = LinkedLoop(
                self.robot,
                link,
                rate=rate,
                settings=settings,
                planner_factory=planner_factory,
                fast_start=fast_start,
                max_restarts=max_restarts,
            )
        elif isolate:
            self.loop = LoopProcess(
                self.robot,
                rate=rate,
                settings=settings,
                planner_factory=planner_factory,
                fast_start=fast_start,
                max_restarts=max_restarts,
            )
        else:
            self.loop = ControlLoop(
                self.robot, rate=rate, settings=settings, planner_factory=planner_factory
            )
        self.server: viser.ViserServer | None = None
        self.gui: SandboxGui | None = None
        self.inbound: InboundGate | None = None
        self.roles = Roles(view_only)
        self._old_switch_interval: float | None = None

    @property
    def port(self) -> int:
        if self.server is None:
            raise AppError("the sandbox is not running")
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}"

    def start(self) -> Sandbox:
        if self.server is not None:
            return self
        check_port_free(self.host, self.requested_port)
        self.loop.start(realtime=self.realtime)  # before viser: the child is spawned clean
        with bounded_http_paths():  # viser's file server answers a long path with 500
            server = viser.ViserServer(
                host=self.host, port=self.requested_port, verbose=self.verbose
            )
        if self.requested_port != 0 and server.get_port() != self.requested_port:
            server.stop()  # viser moved to another port: the address was taken meanwhile
            self.loop.stop()
            raise PortInUse(f"port {self.requested_port} on {self.host} is already in use")
        self.server = server
        refuse_share_requests(server)
        try:
            self.gui = SandboxGui(
                server, self.loop, self.robot, self.roles, self.publish_rate, self.runs_dir,
                self.record_limit_s,
            )  # fmt: skip
            self.inbound = InboundGate.install(server, self.gui)
        except Exception:
            server.stop()
            self.server = None
            self.loop.stop()
            raise
        if self.switch_interval is not None and isinstance(self.loop, ControlLoop):
            self._old_switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(self.switch_interval)
        self.gui.publisher.start()
        return self

    def stop(self) -> None:
        """Stop the publisher, tell the browsers, stop the loop and the server (frees the
        port)."""
        if self.gui is not None:
            self.gui.recording.shutdown()  # a recording in progress is ended and written
            self.gui.publisher.stop()
            self.gui.planned.cancel("the server stops")  # a running search's result is dropped
            if self.server is not None and self.gui.show_stopped():
                time.sleep(STOPPED_GRACE)
        self.loop.stop()
        if self.server is not None:
            self.server.stop()
            self.server = None
        if self.gui is not None:
            self.gui.scene.close()  # after the server: no gizmo event comes any more
        if self._old_switch_interval is not None:
            sys.setswitchinterval(self._old_switch_interval)
            self._old_switch_interval = None

    def __enter__(self) -> Sandbox:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to bind (default 127.0.0.1; 0.0.0.0 exposes the robot to the network)",
    )
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="port (default 8080)")
    add_robot_options(parser)
    add_rate_option(parser)
    parser.add_argument(
        "--publish-rate", type=float, default=30.0, help="browser refresh rate [Hz] (30–60)"
    )
    add_algorithm_option(parser, help="initial solver")
    parser.add_argument(
        "--view-only",
        action="store_true",
        help="one driver (the first client to connect); every other client only watches",
    )
    parser.add_argument(
        "--max-restarts",
        type=int,
        default=MAX_RESTARTS,
        help=f"restarts of a control loop process that died before the server gives up "
        f"and exits with status {EXIT_LOOP_FAILED} (default {MAX_RESTARTS})",
    )
    parser.add_argument(
        "--runs-dir",
        type=Path,
        default=DEFAULT_RUNS_DIR,
        metavar="DIR",
        help="where the panel's Record button saves sessions (default ./runs; created "
        "when the first one is saved)",
    )
    parser.add_argument(
        "--record-limit",
        type=float,
        default=DEFAULT_LIMIT_S,
        metavar="SECONDS",
        help=f"a recording stops by itself (saved and sent) after this robot time "
        f"(1–{MAX_LIMIT_S:g}; default {DEFAULT_LIMIT_S:g}: ≈ 240 MB held at 1 kHz)",
    )
    add_link_options(parser)


def stop_resource_tracker() -> None:
    """Stop multiprocessing's resource tracker now and reap it (it would outlive us as
    an orphan for a moment otherwise); private API, skipped where it is missing.

    multiprocessing's exit finalizers run first, as they would at exit (its
    ``_exit_function``): a loop child's queue still referenced here keeps semaphores
    registered, which the stopped tracker unlinks as "leaked"; their finalizers then
    failed at exit (a FileNotFoundError traceback each, in CI) and started a second
    tracker to unregister them (a KeyError traceback)."""
    from multiprocessing import resource_tracker, util

    tracker = getattr(resource_tracker, "_resource_tracker", None)
    stop = getattr(tracker, "_stop", None)
    if stop is None:
        return
    try:
        run_finalizers = getattr(util, "_run_finalizers", None)
        if run_finalizers is not None:
            run_finalizers(0)  # exit priority >= 0: semaphores unlinked and unregistered
        stop()
    except Exception as exc:  # never let the clean-up fail the stop
        log.debug("resource tracker stop failed: %r", exc)


def _raise_stop(signum: int, frame: FrameType | None) -> None:
    raise ServerStop(signal.Signals(signum).name)


def run(args: argparse.Namespace) -> int:
    """``space-teleop serve``: serve until Ctrl-C, SIGTERM or SIGHUP (one line, exit 0), or
    until the control loop died more often than allowed (exit 3)."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)  # no line per open/close
    # `kill -USR1 PID` writes every thread's stack to stderr (a hang, diagnosed live)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    if args.host in ("0.0.0.0", "::", ""):
        print(
            f"space-teleop: warning: binding {args.host or 'all interfaces'}: anyone on "
            "your network can open the sandbox and drive the robot",
            file=sys.stderr,
        )
    sandbox = Sandbox(
        load_robot(args),
        args.host,
        args.port,
        rate=args.rate,
        publish_rate=args.publish_rate,
        algorithm=args.algorithm,
        view_only=args.view_only,
        fast_start=True,
        max_restarts=args.max_restarts,
        verbose=False,
        link=link_settings(args) if link_given(args) else None,
        runs_dir=args.runs_dir,
        record_limit_s=args.record_limit,
    )
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _raise_stop)
    reason, status = "Ctrl-C", 0
    t_stop = time.monotonic()
    try:
        try:
            sandbox.start()
        except BaseException:  # e.g. Ctrl-C while starting: free the port before leaving
            sandbox.stop()
            raise
        mode = "view-only (first client drives)" if args.view_only else "all clients drive"
        loop = sandbox.loop
        planner = loop.planner_status() if isinstance(loop, LoopProcess) else ""
        print(
            f"space-teleop: sandbox on {sandbox.url} · {args.rate:g} Hz loop · {mode} · "
            f"{planner} · Ctrl-C to stop",
            flush=True,
        )
        while True:
            time.sleep(0.2)
            failed = getattr(sandbox.loop, "failed", None)
            if failed:
                reason, status = failed, EXIT_LOOP_FAILED
                break
    except KeyboardInterrupt:
        pass
    except ServerStop as stop:
        reason = str(stop)
    finally:
        for signum in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(signum, signal.SIG_IGN)  # a second signal must not cut the stop
        t_stop = time.monotonic()
        sandbox.stop()
        stop_resource_tracker()
    print(
        f"space-teleop: stopped ({reason}) in {time.monotonic() - t_stop:.1f} s",
        file=sys.stderr,
        flush=True,
    )
    return status
