"""Each client's first view: a camera that frames the whole robot in the part of its
viewport the panel leaves free (the right part of a landscape screen, the top of a
portrait one).

The browser reports its viewport (the camera's aspect) only after it connects, so the
framing is applied once, at the client's first camera message; later the client's
own orbiting is left alone.
"""

from __future__ import annotations

import logging
import math
import threading
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

ROBOT_CENTER = np.array([0.9, 0.0, 0.2])  # [m] world, the satellite and arm at home
ROBOT_RADIUS = {"landscape": 4.4, "portrait": 3.8}  # [m] what must fit (panels foreshortened)
PANEL_FRACTION = 0.32  # of a landscape viewport's width covered by the floating panel
PANEL_BOTTOM = 0.58  # of a portrait viewport's height covered by the panel (bottom sheet)
PORTRAIT = 0.9  # aspect (width / height) below which the panel covers the bottom
LANDSCAPE_VIEW = np.array([-0.55, 0.72, -0.42])  # camera → robot, landscape
PORTRAIT_VIEW = np.array([-0.78, 0.42, -0.46])  # panels recede in depth on a tall screen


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


class ViewportFraming:
    """Frames each new client's camera once."""

    def __init__(self) -> None:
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
            try:
                self.frame(client, float(camera.aspect), float(camera.fov))
            except Exception as exc:  # the client may be gone already
                log.debug("framing the camera failed: %r", exc)

    def frame(self, client: Any, aspect: float, fov: float) -> None:
        """Point ``client``'s camera at the robot, in the part the panel leaves free."""
        if aspect < PORTRAIT:
            pose = camera_pose(aspect, fov, 0.0, PANEL_BOTTOM)
        else:
            pose = camera_pose(aspect, fov, PANEL_FRACTION, 0.0)
        with client.atomic():
            client.camera.up_direction = pose["up"]
            client.camera.position = pose["position"]
            client.camera.look_at = pose["look_at"]

    def forget(self, client_id: int) -> None:
        with self._lock:
            self._pending.discard(client_id)
