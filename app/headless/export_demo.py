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
import json
import shutil
from pathlib import Path

import viser

from ..errors import AppError
from ..options import load_robot
from ..sandbox.scene import CAMERA
from ..scenarios import load_scenario
from .output import commit, prepare_out
from .simulate import add_run_options, run_with_progress

CLIENT_HTML = Path(viser.__file__).parent / "client" / "build" / "index.html"
RECORDING = "recording.viser"


def _vec(v: tuple[float, float, float]) -> str:
    return ",".join(f"{x:g}" for x in v)


def index_html() -> str:
    """The viser client with a redirect to ``?playbackPath=recording.viser`` (+ camera)."""
    if not CLIENT_HTML.exists():
        raise AppError(f"viser's client build is missing ({CLIENT_HTML})")
    html = CLIENT_HTML.read_text(encoding="utf-8")
    params = (
        f"playbackPath={RECORDING}&initialCameraPosition={_vec(CAMERA['position'])}"
        f"&initialCameraLookAt={_vec(CAMERA['look_at'])}&initialCameraUp={_vec(CAMERA['up'])}"
    )
    script = (
        "<script>/* space-teleop demo: play the recording next to this file */"
        "if(!new URLSearchParams(location.search).has('playbackPath')){"
        f"history.replaceState(null,'',location.pathname+'?{params}');}}</script>"
    )
    head = html.index("<head>") + len("<head>")
    return html[:head] + script + html[head:]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_options(parser)
    parser.add_argument("--fps", type=float, default=20.0, help="recorded frames per second")


def export(args: argparse.Namespace) -> dict:
    scenario = load_scenario(args.scenario)
    if not args.fps > 0:
        raise AppError("--fps must be > 0")
    robot = load_robot(args)
    html = index_html()
    tmp = prepare_out(args.out)
    try:
        duration = scenario.duration if args.duration is None else args.duration
        result = run_with_progress(
            robot,
            scenario,
            args.algorithm,
            rate=args.rate,
            duration=args.duration,
            every=max(1, int(args.rate / 50)),  # the trace is not exported
            record_fps=args.fps,
        )
        size = result.recorder.finish(tmp / RECORDING)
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
