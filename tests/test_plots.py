"""The live plots' units, scales and ghost series (app/sandbox/plots.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from space_teleop.app.sandbox.plots import SPECS, publish_plots, unit_for
from space_teleop.app.sandbox.scene import Shown


@pytest.mark.parametrize(
    ("peak", "unit", "factor", "label"),
    [
        (1.7e-8, "rad", 1e9, "nrad"),  # 1e-6° of attitude error
        (0.629, "m", 1e3, "mm"),
        (2.5, "rad/s", 1.0, "rad/s"),
        (0.0, "rad/s", 1.0, "rad/s"),
    ],
)
def test_unit_brings_the_peak_into_1_to_1000(peak, unit, factor, label) -> None:
    f, name = unit_for(peak, unit)
    assert (f, name) == (pytest.approx(factor), label)
    assert peak == 0.0 or 1.0 <= peak * f < 1000.0


def test_power_of_ten_for_a_compound_unit() -> None:
    f, name = unit_for(3e-11, "N·s | N·m·s", prefix=False)
    assert name == "10⁻¹² N·s | N·m·s" and 1.0 <= 3e-11 * f < 1000.0


def _history(samples: int = 5, idle: bool = False) -> np.ndarray:
    h = np.zeros((11, samples))
    h[0] = np.arange(samples) * 0.1
    if not idle:
        h[1], h[2] = 2e-8, 5e-8  # attitude [rad], ghost
        h[3], h[8] = 0.3, 0.02  # ee [m], ‖θ̇‖ [rad/s]
    return h


def test_ghost_series_only_while_the_ghost_runs_and_an_idle_axis() -> None:
    plots = {key: SimpleNamespace(series=(), title="", scales={}, data=()) for key in SPECS}
    shown = Shown()
    publish_plots(plots, _history(), False, shown)
    assert len(plots["attitude"].series) == 2 and len(plots["attitude"].data) == 2
    assert plots["attitude"].title == "Base attitude error ‖e_b‖ [nrad]"
    assert np.allclose(plots["attitude"].data[1], 20.0)
    assert plots["ee"].title.endswith("[mm]") and np.allclose(plots["ee"].data[1], 300.0)
    publish_plots(plots, _history(), True, shown)
    assert len(plots["attitude"].series) == 3 and len(plots["attitude"].data) == 3
    assert plots["attitude"].series[2]["label"] == "ghost"
    publish_plots(plots, _history(idle=True), False, shown)
    assert plots["speed"].scales["y"] == {"range": (0.0, 1.0)}  # not "0 0 0"
    assert len(plots["speed"].series) == 2
