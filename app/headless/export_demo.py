"""``space-teleop export-demo``: a self-contained static web demo of one scenario run.

``DIR/index.html`` is viser's client build (one file) with a few lines added in its
``<head>`` that point the client at ``DIR/recording.viser`` (viser's
``?playbackPath=`` mode) and at the GUI's camera; the client then plays the
recording in a loop, with no Python server. Browsers do not fetch files from
``file://`` pages, so serve the directory over HTTP::

    space-teleop export-demo --scenario circle --out demo
    python -m http.server --directory demo 8000   # then open http://127.0.0.1:8000/
"""

from __future__ import annotations

import argparse
import html as html_text
import json
import math
import shutil
from pathlib import Path

import numpy as np
import viser

from ..errors import AppError
from ..options import load_robot
from ..scenarios import load_scenario
from .output import commit, prepare_out
from .simulate import add_run_options, run_with_progress
from .trace import TraceRecorder

CLIENT_HTML = Path(viser.__file__).parent / "client" / "build" / "index.html"
RECORDING = "recording.viser"
PLOTS = "plots.png"
FOV = math.radians(75.0)  # viser's default vertical field of view
DEMO_VIEW = np.array([-0.5, 0.6, -0.75])  # camera → motion: steeper than the sandbox's, so
# a motion in the horizontal plane (the circle) opens up
OVERLAY_CSS = (
    "#st-caption{position:fixed;top:12px;left:12px;max-width:min(46vw,560px);z-index:10;"
    "color:#eee;font:14px/1.4 system-ui,sans-serif;background:rgba(15,15,20,.78);"
    "padding:10px 14px;border-radius:8px;pointer-events:none}"
    "#st-caption h1{font-size:18px;margin:0 0 4px}#st-caption p{margin:2px 0}"
    "#st-plots{position:fixed;right:12px;bottom:64px;width:min(34vw,420px);z-index:10;"
    "border-radius:6px;background:rgba(255,255,255,.92);pointer-events:none}"
)


def _vec(v: tuple[float, float, float]) -> str:
    return ",".join(f"{x:g}" for x in v)


def demo_camera(ee: np.ndarray, base: np.ndarray) -> dict[str, tuple[float, ...]]:
    """A camera framing the motion: the end effector's path (k, 3) and the base (3,),
    seen from above and aside (:data:`DEMO_VIEW`), with a margin."""
    lo, hi = ee.min(axis=0), ee.max(axis=0)
    middle = 0.5 * (lo + hi)  # of the end effector's path
    reach = float(np.linalg.norm(middle - base))
    center = 0.8 * middle + 0.2 * base  # the path, with the arm leading to it
    radius = 0.4 * reach + 0.5 * float(np.linalg.norm(hi - lo)) + 0.3
    distance = radius / math.sin(0.5 * FOV)
    view = DEMO_VIEW / np.linalg.norm(DEMO_VIEW)
    return {
        "position": tuple(np.round(center - view * distance, 3)),
        "look_at": tuple(np.round(center, 3)),
        "up": (0.0, 0.0, 1.0),
    }


def index_html(
    title: str = "space-teleop demo",
    caption: str = "",
    camera: dict[str, tuple[float, ...]] | None = None,
    plots: bool = False,
) -> str:
    """The viser client with a redirect to ``?playbackPath=recording.viser`` (dark
    mode, the camera), a title and caption over the view and, with ``plots``, the
    run's plots (``plots.png``) in a corner."""
    if not CLIENT_HTML.exists():
        raise AppError(f"viser's client build is missing ({CLIENT_HTML})")
    html = CLIENT_HTML.read_text(encoding="utf-8")
    camera = camera or {"position": (6.0, -7.5, 4.0), "look_at": (1.0, 0.0, 0.2), "up": (0, 0, 1)}
    params = (
        f"playbackPath={RECORDING}&darkMode"
        f"&initialCameraPosition={_vec(camera['position'])}"
        f"&initialCameraLookAt={_vec(camera['look_at'])}&initialCameraUp={_vec(camera['up'])}"
    )
    script = (
        "<script>/* space-teleop demo: play the recording next to this file */"
        "if(!new URLSearchParams(location.search).has('playbackPath')){"
        f"history.replaceState(null,'',location.pathname+'?{params}');}}</script>"
    )
    overlay = (
        f"<style>{OVERLAY_CSS}</style><div id='st-caption'><h1>{html_text.escape(title)}</h1>"
        f"<p>{html_text.escape(caption)}</p></div>"
        + (
            f"<img id='st-plots' src='{PLOTS}' alt='attitude and end-effector error'>"
            if plots
            else ""
        )
    )
    head = html.index("<head>") + len("<head>")
    html = html[:head] + script + html[head:]
    body = html.index("<body>") + len("<body>") if "<body>" in html else html.index("</head>")
    return html[:body] + overlay + html[body:]


def write_demo_plots(trace: TraceRecorder, path: Path) -> None:
    """Base attitude error and end-effector error vs t, two small panels (PNG)."""
    from matplotlib.figure import Figure

    from ..sandbox.plots import unit_for

    k = trace.count
    t = trace.t[:k]
    attitude = np.linalg.norm(trace.att_err[:k], axis=1)  # [rad]
    factor, unit = unit_for(float(attitude.max(initial=0.0)), "rad")
    fig = Figure(figsize=(4.6, 2.9), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(t, attitude * factor, color="#d62728")
    top.set_ylabel(f"attitude [{unit}]")
    top.set_ylim(bottom=0.0)
    bottom.plot(t, trace.ee_mm[:k], color="#1f77b4")
    bottom.set_ylabel("ee error [mm]")
    bottom.set_xlabel("t [s]")
    bottom.set_ylim(bottom=0.0)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=100)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_options(parser)
    parser.add_argument("--fps", type=float, default=20.0, help="recorded frames per second")


def export(args: argparse.Namespace) -> dict:
    scenario = load_scenario(args.scenario)
    if not args.fps > 0:
        raise AppError("--fps must be > 0")
    robot = load_robot(args)
    index_html()  # the client build is there (fail before the run)
    tmp = prepare_out(args.out)
    try:
        duration = scenario.duration if args.duration is None else args.duration
        result = run_with_progress(
            robot,
            scenario,
            args.algorithm,
            rate=args.rate,
            duration=args.duration,
            every=max(1, int(args.rate / 50)),  # the trace feeds the demo's plots only
            record_fps=args.fps,
        )
        size = result.recorder.finish(tmp / RECORDING)
        trace = result.trace
        trace.matrix()  # fills in the end-effector poses
        k = trace.count
        title = (
            f"{scenario.name} · {args.algorithm} · {robot.n}-joint arm on a free-floating satellite"
        )
        caption = (
            f"{scenario.description} Replay of a {duration:g} s headless run: the gold bus and "
            "its solar arrays float freely; the yellow line is the end effector's recent "
            "path, the orange dot its target. Plots: base attitude error and end-effector error."
        )
        write_demo_plots(trace, tmp / PLOTS)
        camera = demo_camera(trace.ee[:k, :3], trace.q[:k, :3].mean(axis=0))
        html = index_html(title, caption, camera, plots=True)
        (tmp / "index.html").write_text(html, encoding="utf-8")
        info = {
            "scenario": scenario.name,
            "description": scenario.description,
            "algorithm": args.algorithm,
            "duration_s": duration,
            "frames": result.recorder.frames,
            "recording_bytes": size,
            "viser_version": viser.__version__,
            "open": "python -m http.server --directory <this dir> 8000, then http://127.0.0.1:8000/",
        }
        (tmp / "demo.json").write_text(json.dumps(info, indent=2) + "\n")
        commit(tmp, args.out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return info


def run(args: argparse.Namespace) -> int:
    info = export(args)
    total = sum(p.stat().st_size for p in Path(args.out).iterdir())
    print(
        f"demo of '{info['scenario']}' ({info['frames']} frames, {total / 1e6:.2f} MB) in "
        f"{args.out}\nopen it with: python -m http.server --directory {args.out} 8000  "
        "→ http://127.0.0.1:8000/"
    )
    return 0
