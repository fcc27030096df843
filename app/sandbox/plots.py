"""The Plots tab: live plots with units chosen for the values shown (µrad, mm, …), a
floor to their scale so an idle plot reads 0–1 rather than "0 0 0", and the ghost's
series only while the ghost runs.

uPlot formats tick labels to three decimals and viser passes it no formatter, so the
values are scaled instead: each plot picks the SI prefix that brings its largest value
into [1, 1000) and names it in its title. A unitless plot keeps a 0–1 axis (grown when a
value exceeds 1) and may name what its values are a fraction of (the torque plot's
"peak τ / effort").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

PREFIXES = {-12: "p", -9: "n", -6: "µ", -3: "m", 0: "", 3: "k"}
SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
MAIN, GHOST = "#e8453c", "#4c9be8"


@dataclass(frozen=True)
class PlotSpec:
    """One plot: its title, its values' SI unit (None: unitless, not rescaled), the
    history columns it shows (main, then the ghost's or other series) and their labels."""

    title: str
    unit: str | None
    columns: tuple[int, ...]
    labels: tuple[str, ...]
    ghost_column: int | None = None  # the ghost's series, shown only while it runs
    prefix: bool = True  # an SI prefix on the unit (else a power of ten in front)
    label: str | None = None  # a unitless plot's label in the title (not rescaled)


# History rows (publisher): t, attitude [rad], ghost attitude, ee [m], ghost ee,
# activation (joint position, joint speed, clearance), ‖θ̇‖ [rad/s], ghost ‖θ̇‖,
# momentum residual, joint torque (TORQUE_COLUMN: see torque_spec), link load [N].
SPECS = {
    "attitude": PlotSpec("Base attitude error ‖e_b‖", "rad", (1,), ("main",), 2),
    "ee": PlotSpec("End-effector position error", "m", (3,), ("main",), 4),
    "activation": PlotSpec(
        "Max constraint activation h",
        None,
        (5, 6, 7),
        ("joint position", "joint speed", "clearance"),
    ),
    "speed": PlotSpec("Joint speed ‖θ̇‖", "rad/s", (8,), ("main",), 9),
    "momentum": PlotSpec(
        "Momentum residual ‖h − h₀‖", "N·s | N·m·s", (10,), ("main",), prefix=False
    ),
}
COLORS = (MAIN, GHOST, "#3cb44b")
TORQUE_COLUMN = 11
TORQUE_TITLE = "Joint torque (inverse dynamics)"
LINK_LOAD_COLUMN = 12
LINK_LOAD = PlotSpec(
    "Link load (inverse dynamics) max ‖fⱼ‖", "N", (LINK_LOAD_COLUMN,), ("main",)
)  # the force through the most loaded arm joint (TorqueMeter.link_force)


def torque_spec(ratio: bool) -> PlotSpec:
    """The torque plot (:class:`~.torque.TorqueMeter`): ``max_i |τ_i| / effort_i`` when
    the URDF gives every joint an effort (``ratio``), else ``max_i |τ_i|`` in N·m."""
    if ratio:
        return PlotSpec(
            TORQUE_TITLE + " max |τᵢ|/effortᵢ", None, (TORQUE_COLUMN,), ("main",),
            label="peak τ / effort",
        )  # fmt: skip
    return PlotSpec(TORQUE_TITLE + " max |τᵢ|", "N·m", (TORQUE_COLUMN,), ("main",))


def plot_specs(torque_ratio: bool) -> dict[str, PlotSpec]:
    """Every plot of the Plots tab: :data:`SPECS`, the torque and the link-load plot."""
    return {**SPECS, "torque": torque_spec(torque_ratio), "link_load": LINK_LOAD}


def title_of(spec: PlotSpec, unit: str | None) -> str:
    """``spec``'s title with its unit (or its unitless label) in brackets."""
    name = unit or spec.label
    return spec.title + (f" [{name}]" if name else "")


def unit_for(peak: float, unit: str, prefix: bool = True) -> tuple[float, str]:
    """(factor, unit label) that bring ``peak`` into [1, 1000): ``(1e6, "µrad")``."""
    if not np.isfinite(peak) or peak <= 0.0:
        return 1.0, unit
    exponent = 3 * math.floor(math.log10(peak) / 3)
    exponent = min(max(exponent, min(PREFIXES)), max(PREFIXES))
    if prefix:
        return 10.0 ** (-exponent), PREFIXES[exponent] + unit
    if exponent == 0:
        return 1.0, unit
    return 10.0 ** (-exponent), f"10{str(exponent).translate(SUPERSCRIPT)} {unit}"


def series_of(spec: PlotSpec, ghost: bool) -> tuple[dict[str, Any], ...]:
    labels = list(spec.labels) + (["ghost"] if ghost and spec.ghost_column is not None else [])
    return ({"label": "t [s]"},) + tuple(
        {"label": label, "stroke": COLORS[i % len(COLORS)], "width": 2}
        for i, label in enumerate(labels)
    )


def build_plots(gui: Any, specs: dict[str, PlotSpec] = SPECS) -> dict[str, Any]:
    """The plot handles, in the current GUI container (the Plots tab)."""
    plots = {}
    for key, spec in specs.items():
        series = series_of(spec, ghost=False)
        plots[key] = gui.add_uplot(
            data=tuple(np.zeros(2) for _ in series),
            series=series,
            title=title_of(spec, spec.unit),
            scales={"x": {"time": False}, "y": {"range": (0.0, 1.0)}},
            aspect=2.0,
        )
    return plots


def publish_plots(
    plots: dict[str, Any],
    history: np.ndarray,
    ghost: bool,
    shown: Any,
    specs: dict[str, PlotSpec] = SPECS,
) -> None:
    """Write each plot from ``history`` (columns × samples): units, scale and series."""
    t = history[0]
    for key, spec in specs.items():
        handle = plots[key]
        columns = list(spec.columns)
        if ghost and spec.ghost_column is not None:
            columns.append(spec.ghost_column)
        values = history[columns]
        peak = float(np.max(np.abs(values))) if values.size else 0.0
        factor, unit = (1.0, "") if spec.unit is None else unit_for(peak, spec.unit, spec.prefix)
        title = title_of(spec, unit)
        top: float | str = "auto" if peak * factor > 0.0 else 1.0  # all zero: 0–1, not "0 0 0"
        series = series_of(spec, ghost and spec.ghost_column is not None)
        with_ghost = len(series) - 1 > len(spec.columns)
        if shown.get(f"plot:{key}:series") != with_ghost:
            handle.series = series
            shown.remember(f"plot:{key}:series", with_ghost)
        shown.set(f"plot:{key}:title", handle, "title", title)
        if spec.unit is None:  # a fraction: 0–1, unless a value exceeds 1
            top = 1.0 if peak <= 1.0 else "auto"
        if shown.get(f"plot:{key}:top") != top:
            y = {} if top == "auto" else {"range": (0.0, top)}
            handle.scales = {"x": {"time": False}, "y": y}
            shown.remember(f"plot:{key}:top", top)
        data = (t, *(np.ascontiguousarray(values[i] * factor) for i in range(len(columns))))
        handle.data = data
