"""Every use of viser's private internals, in one place (pinned: ``viser>=1.1.1,<1.2``).

The sandbox needs three things viser has no public API for:

- putting a valid value back into a GUI handle whose stored value a client corrupted
  (:func:`restore_value`: the handle's ``_impl.value``);
- refusing the clients' "share URL" requests, which would open a public tunnel
  (:func:`remove_share_url_handlers`: ``viser._messages`` and the server's
  ``_websock_server`` handlers);
- posing a :class:`~viser.extras.ViserUrdf` by writing its joint frames directly
  instead of ``update_cfg`` (:func:`urdf_joint_frames`: ``_joint_map_values``,
  ``_joint_frames``, ``_urdf``), which costs the control loop far less time.

``tests/test_viser_internals.py`` fails loudly when the installed viser is outside
:data:`VISER_RANGE` or one of :data:`PRIVATE_NAMES` is gone.
"""

from __future__ import annotations

import logging
from typing import Any

import viser
from viser.extras import ViserUrdf

log = logging.getLogger(__name__)

VISER_RANGE = ("1.1.1", "1.2")  # [lowest, first excluded): the pin in pyproject.toml

# (object, attribute) names this module reads; checked by the test.
PRIVATE_NAMES = {
    "viser": ("_messages",),
    "viser._messages": ("ShareUrlRequest", "ShareUrlDisconnect"),
    "ViserServer": ("_websock_server",),
    "WebsockServer": ("unregister_handler",),
    "GuiInputHandle": ("_impl",),
    "_GuiHandleState": ("value",),
    "ViserUrdf": ("_joint_map_values", "_joint_frames", "_urdf"),
}


def restore_value(handle: Any, value: Any) -> None:
    """Put ``value`` back into a GUI handle whose stored value a client corrupted."""
    handle._impl.value = value  # viser already replaced it: its setter would fail
    handle.value = value  # and send the valid value back to the browsers


def remove_share_url_handlers(server: viser.ViserServer) -> None:
    """Unregister the server's handlers of the clients' share-URL messages."""
    from viser import _messages

    websock = getattr(server, "_websock_server", None)
    for message in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        try:
            websock.unregister_handler(message)  # type: ignore[union-attr]
        except (AttributeError, AssertionError, KeyError):
            log.debug("no %s handler to remove", message.__name__)


def urdf_joint_frames(vis: ViserUrdf) -> tuple[list[Any], list[Any], list[str]]:
    """``(yourdfpy joints, their scene frames, actuated joint names)`` of ``vis``; empty
    lists if viser's internals differ (the caller then uses ``update_cfg``)."""
    joints = list(getattr(vis, "_joint_map_values", []))
    frames = list(getattr(vis, "_joint_frames", []))
    urdf = getattr(vis, "_urdf", None)
    names = list(getattr(urdf, "actuated_joint_names", []))
    return joints, frames, names
