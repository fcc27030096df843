"""The portrait (phone) first view: fit_camera keeps every point inside the free band,
as tightly as the window allows (app/sandbox/viewport.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from space_teleop.app.sandbox.phone import SHEET_FRACTION
from space_teleop.app.sandbox.viewport import PHONE_VIEW, fit_camera, phone_window


def _screen(pose: dict, points: np.ndarray, fov: float, aspect: float) -> np.ndarray:
    """(k, 2) normalised screen coordinates (x right, y up, −1 … 1) of ``points``."""
    c, look = np.array(pose["position"]), np.array(pose["look_at"])
    d = (look - c) / np.linalg.norm(look - c)
    right = np.cross(d, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    rel = points - c
    depth = rel @ d
    assert np.all(depth > 0.0), "a point behind the camera"
    tan_v = math.tan(0.5 * fov)
    return np.column_stack(((rel @ right) / depth / (tan_v * aspect), (rel @ up) / depth / tan_v))


@pytest.mark.parametrize("seed", range(5))
def test_every_point_is_in_the_window_and_the_fit_is_tight(seed: int) -> None:
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(300, 3)) * rng.uniform(0.3, 4.0, size=3) + rng.normal(size=3)
    fov, aspect = math.radians(75.0), 390.0 / 844.0
    window = phone_window()
    view = PHONE_VIEW if seed == 0 else rng.normal(size=3) * (1, 1, 0.3) + (0, 0, -0.5)
    pose = fit_camera(points, view, fov, aspect, window)
    xy = _screen(pose, points, fov, aspect)
    left, right, bottom, top = window
    slack = 1e-3  # the pose is rounded to the millimetre
    assert xy[:, 0].min() >= left - slack and xy[:, 0].max() <= right + slack
    assert xy[:, 1].min() >= bottom - slack and xy[:, 1].max() <= top + slack
    # tight: on one axis the points reach both edges; centred on the other
    gaps = np.array([xy[:, 0].min() - left, right - xy[:, 0].max()])
    gaps_v = np.array([xy[:, 1].min() - bottom, top - xy[:, 1].max()])
    assert min(gaps.max(), gaps_v.max()) < 0.01
    assert abs(gaps[0] - gaps[1]) < 0.01 and abs(gaps_v[0] - gaps_v[1]) < 0.01


def test_the_phone_window_is_the_band_above_the_sheet() -> None:
    left, right, bottom, top = phone_window(0.0)
    assert (left, right, top) == (-1.0, 1.0, 1.0)
    assert bottom == pytest.approx(-1.0 + 2.0 * SHEET_FRACTION)  # screen y of the sheet's top


class _Camera:
    def __init__(self, position: tuple[float, float, float]) -> None:
        self.position, self.aspect, self.fov = np.array(position), 1.6, 1.0
        self.up_direction = self.look_at = None
        self.callbacks: list = []

    def on_update(self, fn):
        self.callbacks.append(fn)
        return fn


class _Client:
    client_id = 7

    def __init__(self, position: tuple[float, float, float]) -> None:
        self.camera = _Camera(position)

    def atomic(self):
        import contextlib

        return contextlib.nullcontext()


@pytest.mark.parametrize(
    ("first", "framed"),
    [((3.0, -4.0, 2.0), True), ((3.0, 3.0, 3.0), True), ((2.3, -1.5, 0.5), False)],
)
def test_a_view_chosen_in_the_url_is_not_reframed(first, framed: bool) -> None:
    """A first camera at the server's initial position or viser's built-in one (float32
    round trip) is framed once; one elsewhere (the page's ?initialCameraPosition=…) is
    left where it is."""
    from space_teleop.app.sandbox.viewport import ViewportFraming

    framing = ViewportFraming(None, np.array([3.0, -4.0, 2.0]))
    client = _Client(tuple(np.float32(v) for v in first))
    framing.attach(client)
    before = client.camera.position.copy()
    client.camera.callbacks[0](client.camera)
    moved = not np.array_equal(np.asarray(client.camera.position), before)
    assert moved is framed
