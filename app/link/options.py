"""The link's command-line options (issue #15), for ``serve`` and ``simulate``.

``--delay S`` (round trip, split evenly), or ``--delay-up S`` / ``--delay-down S``
(one way), or ``--link-preset NAME``; ``--jitter S``, ``--drop-rate P`` and
``--link-seed N`` for both directions. All default to an ideal, zero-delay link.
:func:`link_settings` turns the parsed options into :class:`~.model.LinkSettings`
(conflicts and ranges are checked there, with the messages of
:class:`~.model.LinkSettingsError`).
"""

from __future__ import annotations

import argparse
import math

from .model import MAX_DELAY_S, PRESET_NAMES, LinkSettings


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number of seconds: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds, got {text!r}")
    return value


def add_link_options(parser: argparse.ArgumentParser) -> None:
    """Add the link options to ``parser`` (read them back with :func:`link_settings`)."""
    group = parser.add_argument_group(
        "communication link (default: none, zero delay)",
        "commands travel the uplink, telemetry the downlink; the robot's loop runs "
        "unaffected. --delay is a round trip split evenly; a preset is a round trip too.",
    )
    group.add_argument(
        "--delay", type=_seconds, default=None, metavar="S", help="round-trip delay [s]"
    )
    group.add_argument(
        "--delay-up",
        type=_seconds,
        default=None,
        metavar="S",
        help=f"operator → robot delay [s], 0–{MAX_DELAY_S:g}",
    )
    group.add_argument(
        "--delay-down",
        type=_seconds,
        default=None,
        metavar="S",
        help=f"robot → operator delay [s], 0–{MAX_DELAY_S:g}",
    )
    group.add_argument(
        "--link-preset", default=None, choices=PRESET_NAMES, help="a named round trip"
    )
    group.add_argument(
        "--jitter",
        type=_seconds,
        default=0.0,
        metavar="S",
        help="extra delay, uniform in [0, S], each direction (order is kept)",
    )
    group.add_argument(
        "--drop-rate", type=float, default=0.0, metavar="P", help="lost messages, in [0, 1)"
    )
    group.add_argument("--link-seed", type=int, default=0, metavar="N", help="jitter/drop seed")


def link_settings(args: argparse.Namespace) -> LinkSettings:
    """The :class:`LinkSettings` of parsed options (:class:`LinkSettingsError` if bad)."""
    return LinkSettings.from_options(
        delay=args.delay,
        delay_up=args.delay_up,
        delay_down=args.delay_down,
        preset_name=args.link_preset,
        jitter=args.jitter,
        drop_rate=args.drop_rate,
        seed=args.link_seed,
    )


def link_given(args: argparse.Namespace) -> bool:
    """Any link option was given (the sandbox then simulates a link, editable live in
    its Link tab, even ``--delay 0``); none: no link at all (the loop as without one)."""
    one_way = (args.delay, args.delay_up, args.delay_down, args.link_preset)
    return any(v is not None for v in one_way) or bool(args.jitter) or bool(args.drop_rate)
