"""Each client's first view: a camera that frames the whole robot in the part of its
viewport the panel leaves free (the left part of a landscape screen, the top of a
portrait one).

A landscape view fits a sphere around the robot. A portrait view (a phone: viser's
bottom sheet, :mod:`.phone`) has no room to spare: the camera is placed so that every
vertex of the robot's meshes at its initial configuration projects inside the free
band, above the sheet (:func:`fit_camera`, exact for a pinhole camera), with the
end-effector gizmo and the obstacle, looking at the arm's side of the bus and along the
solar panels so that their span recedes in depth.

The browser reports its viewport (the camera's aspect) only after it connects, so the
framing is applied once, at the client's first camera message; later the client's
own orbiting is left alone. A page opened with a view of its own in the URL
(``?initialCameraPosition=…``, which viser puts before the server's initial camera) is
not reframed: its first camera message is neither at the server's initial position nor
at viser's built-in one (:data:`VISER_DEFAULT_POSITION`, which a page reports when its
first message leaves before the server's initial camera arrives).
"""

from __future__ import annotations

import logging
import math
import threading
from typing import Any

import numpy as np

from .phone import SHEET_FRACTION

log = logging.getLogger(__name__)

ROBOT_CENTER = np.array([0.9, 0.0, 0.2])  # [m] world, the satellite and arm at home
ROBOT_RADIUS = {"landscape": 4.4, "portrait": 3.8}  # [m] what must fit (panels foreshortened)
PANEL_FRACTION = 0.32  # of a landscape viewport's width covered by the floating panel
PORTRAIT = 0.9  # aspect (width / height) below which the panel covers the bottom
LANDSCAPE_VIEW = np.array([-0.55, 0.72, -0.42])  # camera → robot, landscape
PORTRAIT_VIEW = np.array([-0.78, 0.42, -0.46])  # panels recede in depth on a tall screen
PHONE_VIEW = np.array([-0.2, 0.8, -0.6])  # camera → robot when fitting the meshes
VISER_DEFAULT_POSITION = np.array([3.0, 3.0, 3.0])  # [m] viser 1.1's built-in first camera
PHONE_MARGIN = 0.06  # of the half-width / half-height kept clear around the fitted robot


def camera_pose(aspect: float, fov: float, cover_right: float, cover_bottom: float) -> dict:
    """``position`` / ``look_at`` / ``up`` framing the robot for a viewport of ``aspect``
    and vertical ``fov`` [rad] whose right ``cover_right`` and bottom ``cover_bottom``
    fractions are covered by the panel."""
    portrait = aspect < PORTRAIT
    view = PORTRAIT_VIEW if portrait else LANDSCAPE_VIEW
    view = view / np.linalg.norm(view)
    radius = ROBOT_RADIUS["portrait" if portrait else "landscape"]
    tan_v = math.tan(0.5 * fov)
    half_v = math.atan(tan_v * (1.0 - cover_bottom))
    half_h = math.atan(tan_v * aspect * (1.0 - cover_right))
    distance = radius / math.sin(min(half_v, half_h))
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(view, up)
    right /= np.linalg.norm(right)
    screen_up = np.cross(right, view)
    # Move the look-at point so the robot sits in the middle of the free part.
    look_at = ROBOT_CENTER + distance * tan_v * (
        right * cover_right * aspect - screen_up * cover_bottom
    )
    position = look_at - view * distance
    return {
        "position": tuple(position.round(3)),
        "look_at": tuple(look_at.round(3)),
        "up": (0.0, 0.0, 1.0),
    }


def fit_camera(
    points: np.ndarray,
    view: np.ndarray,
    fov: float,
    aspect: float,
    window: tuple[float, float, float, float],
) -> dict:
    """The closest camera looking along ``view`` (vertical ``fov`` [rad], ``aspect``,
    z up) that sees every one of ``points`` (k, 3) inside ``window`` = (left, right,
    bottom, top) in normalised screen coordinates (−1 … 1, x right, y up).

    With the camera's depth ``a``, right ``b`` and up ``e`` coordinates unknown, a point
    ``(p_d, p_r, p_u)`` is inside the right edge ``X₁`` when ``b − X₁ a ≥ p_r − X₁ p_d``
    and inside the left edge ``X₀`` when ``X₀ a − b ≥ X₀ p_d − p_r`` (edges as tangents
    of the half angles): the two together bound ``a`` by the largest right-hand sides,
    and the same holds for the vertical edges. The camera moves forward to the tighter
    of the two bounds; on each axis it is then placed so that the points' projected
    extent is centred in the window (bisection: the extent's ends move monotonically
    with the camera's offset).
    """
    d = np.asarray(view, dtype=float)
    d = d / np.linalg.norm(d)
    right = np.cross(d, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    tan_v = math.tan(0.5 * fov)
    tan_h = tan_v * aspect
    left_x, right_x, bottom_y, top_y = window
    pd = points @ d

    def axis(coordinate: np.ndarray, lo: float, hi: float) -> tuple[float, float, float]:
        m_hi = float(np.max(coordinate - hi * pd))
        m_lo = float(np.max(lo * pd - coordinate))
        return -(m_hi + m_lo) / (hi - lo), m_hi, m_lo

    x_lo, x_hi = left_x * tan_h, right_x * tan_h
    y_lo, y_hi = bottom_y * tan_v, top_y * tan_v
    a_h, mh_hi, mh_lo = axis(points @ right, x_lo, x_hi)
    a_v, mv_hi, mv_lo = axis(points @ up, y_lo, y_hi)
    a = min(a_h, a_v)
    depth = pd - a  # > 0: every point in front of the camera

    def centred(coordinate: np.ndarray, lo: float, hi: float, m_hi: float, m_lo: float):
        # offsets in [m_hi + hi a, lo a − m_lo] keep every point inside; the projected
        # extent's centre decreases with the offset: bisect for the window's centre
        low, high = m_hi + hi * a, lo * a - m_lo
        for _ in range(60):
            mid = 0.5 * (low + high)
            x = (coordinate - mid) / depth
            if 0.5 * (x.max() + x.min()) > 0.5 * (lo + hi):
                low = mid
            else:
                high = mid
        return 0.5 * (low + high)

    b = centred(points @ right, x_lo, x_hi, mh_hi, mh_lo)
    e = centred(points @ up, y_lo, y_hi, mv_hi, mv_lo)
    position = a * d + b * right + e * up
    look_at = position + d * (float(np.mean(pd)) - a)  # orbit about the robot's depth
    return {
        "position": tuple(position.round(3)),
        "look_at": tuple(look_at.round(3)),
        "up": (0.0, 0.0, 1.0),
    }


def phone_window(margin: float = PHONE_MARGIN) -> tuple[float, float, float, float]:
    """The free band of a phone's screen (above the sheet), normalised, with a margin."""
    return (-1.0 + margin, 1.0 - margin, -1.0 + 2.0 * SHEET_FRACTION + margin, 1.0 - margin)


class ViewportFraming:
    """Frames each new client's camera once; ``points`` (k, 3) [m, world] are what a
    portrait view must show (the robot's mesh vertices), None: a sphere as landscape."""

    def __init__(
        self, points: np.ndarray | None = None, initial_position: np.ndarray | None = None
    ) -> None:
        self.points = None if points is None or len(points) == 0 else np.asarray(points)
        # [m] where a client's camera starts unless its URL names a view (None: always frame)
        self.initial_position = None if initial_position is None else np.array(initial_position)
        self._pending: set[int] = set()
        self._lock = threading.Lock()

    def attach(self, client: Any) -> None:
        """Frame ``client`` at its first camera message."""
        with self._lock:
            self._pending.add(client.client_id)

        @client.camera.on_update
        def _(camera: Any) -> None:
            with self._lock:
                if client.client_id not in self._pending:
                    return
                self._pending.discard(client.client_id)
            if not self.starts_at_initial(np.asarray(camera.position, dtype=float)):
                return  # the page asked for its own view (URL parameters): keep it
            try:
                self.frame(client, float(camera.aspect), float(camera.fov))
            except Exception as exc:  # the client may be gone already
                log.debug("framing the camera failed: %r", exc)

    def starts_at_initial(self, position: np.ndarray) -> bool:
        """True if a first camera ``position`` [m] is the server's initial one or viser's
        built-in one (to 1 mm: the browser sends it back in float32)."""
        if self.initial_position is None:
            return True
        return any(
            bool(np.allclose(position, p, atol=1e-3))
            for p in (self.initial_position, VISER_DEFAULT_POSITION)
        )

    def frame(self, client: Any, aspect: float, fov: float) -> None:
        """Point ``client``'s camera at the robot, in the part the panel leaves free."""
        if aspect < PORTRAIT and self.points is not None:
            pose = fit_camera(self.points, PHONE_VIEW, fov, aspect, phone_window())
        elif aspect < PORTRAIT:
            pose = camera_pose(aspect, fov, 0.0, SHEET_FRACTION)
        else:
            pose = camera_pose(aspect, fov, PANEL_FRACTION, 0.0)
        with client.atomic():
            client.camera.up_direction = pose["up"]
            client.camera.position = pose["position"]
            client.camera.look_at = pose["look_at"]

    def forget(self, client_id: int) -> None:
        with self._lock:
            self._pending.discard(client_id)
