"""Every use of viser's private internals, in one place (pinned: ``viser>=1.1.1,<1.2``).

The sandbox needs six things viser has no public API for:

- putting a valid value back into a GUI handle whose stored value a client corrupted
  (:func:`restore_value`: the handle's ``_impl.value``);
- refusing the clients' "share URL" requests, which would open a public tunnel
  (:func:`remove_share_url_handlers`: ``viser._messages`` and the server's
  ``_websock_server`` handlers);
- a gate in front of every client message (:func:`connection_of`: each client's
  websocket, to filter its frames before viser decodes them, and to lower its frame
  size limit; the input handles by uuid, ``_gui_input_handle_from_uuid``);
- re-sending a GUI value or a gizmo pose to every client after a refused message
  (:func:`resend_value`, :func:`resend_pose`: ``gui_api._websock_interface``,
  ``api._queue_scene_message``);
- answering an over-long URL path with 404 instead of the 500 that viser's file
  server raises (``OSError: File name too long``) (:func:`bounded_http_paths`: it
  wraps the ``process_request`` viser hands to ``websockets.asyncio.server.serve``
  while the server starts);
- posing a :class:`~viser.extras.ViserUrdf` by writing its joint frames directly
  instead of ``update_cfg`` (:func:`urdf_joint_frames`: ``_joint_map_values``,
  ``_joint_frames``, ``_urdf``), which costs the control loop far less time.

``tests/test_viser_internals.py`` fails loudly when the installed viser is outside
:data:`VISER_RANGE` or one of :data:`PRIVATE_NAMES` is gone.
"""

from __future__ import annotations

import http
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any
from urllib.parse import unquote

import viser
from viser.extras import ViserUrdf

log = logging.getLogger(__name__)

VISER_RANGE = ("1.1.1", "1.2")  # [lowest, first excluded): the pin in pyproject.toml

# (object, attribute) names this module reads; checked by the test.
PRIVATE_NAMES = {
    "viser": ("_messages",),
    "viser._messages": ("ShareUrlRequest", "ShareUrlDisconnect"),
    "ViserServer": ("_websock_server",),
    "WebsockServer": ("unregister_handler", "on_client_connect", "_live_connections"),
    "GuiApi": ("_gui_input_handle_from_uuid",),
    "GuiInputHandle": ("_impl",),
    "_GuiHandleState": ("value", "uuid", "gui_api"),
    "TransformControlsHandle": ("_impl",),
    "_TransformControlsState": ("api", "name", "position", "wxyz"),
    "ViserUrdf": ("_joint_map_values", "_joint_frames", "_urdf"),
}


def restore_value(handle: Any, value: Any) -> None:
    """Put ``value`` back into a GUI handle whose stored value a client corrupted, and
    send it to every browser (viser's setter sends nothing for an unchanged value)."""
    handle._impl.value = value  # viser already replaced it: its setter would fail
    resend_value(handle)


def resend_value(handle: Any) -> None:
    """Send a GUI input's current value to every client (after a refused update)."""
    from viser._messages import GuiUpdateMessage

    impl = handle._impl
    impl.gui_api._websock_interface.queue_message(
        GuiUpdateMessage(impl.uuid, {"value": impl.value})
    )


def resend_pose(handle: Any) -> None:
    """Send a gizmo's current pose to every client (after a refused update)."""
    from viser._messages import SetOrientationMessage, SetPositionMessage

    impl = handle._impl
    queue = impl.api._queue_scene_message
    queue(SetPositionMessage(impl.name, tuple(float(v) for v in impl.position)))
    queue(SetOrientationMessage(impl.name, tuple(float(v) for v in impl.wxyz)))


def input_handle(server: viser.ViserServer, uuid: str) -> Any:
    """The GUI input handle with ``uuid`` (None if there is none)."""
    return server.gui._gui_input_handle_from_uuid.get(uuid)


def handle_uuid(handle: Any) -> str:
    return str(handle._impl.uuid)


def on_websocket_open(server: viser.ViserServer, callback: Any) -> None:
    """Call ``callback(client_id, connection)`` with each client's websockets
    ``ServerConnection`` before viser reads its first message."""
    websock = server._websock_server

    def opened(conn: Any) -> None:
        connection = websock._live_connections.get(conn.client_id)
        if connection is not None:
            callback(conn.client_id, connection)

    websock.on_client_connect(opened)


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


MAX_URL_SEGMENT = 255  # [characters] a path segment longer than this is no file of ours
MAX_URL_PATH = 2048  # [characters] the whole path, before decoding


def long_path(path: str) -> bool:
    """``path`` (a request's, query included) is longer than any file viser serves."""
    path = path.partition("?")[0]
    if len(path) > MAX_URL_PATH:
        return True
    return any(len(s) > MAX_URL_SEGMENT for s in unquote(path).replace("\\", "/").split("/"))


@contextmanager
def bounded_http_paths() -> Iterator[None]:
    """While a :class:`viser.ViserServer` is being created, wrap the HTTP handler it
    gives websockets so that an over-long path gets a 404 (viser's own raises)."""
    import websockets.asyncio.server as ws_server
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    original = ws_server.serve

    def serve(*args: Any, process_request: Any = None, **kwargs: Any) -> Any:
        inner = process_request
        if inner is not None:

            def process_request(connection: Any, request: Any) -> Any:
                if long_path(request.path):
                    return Response(http.HTTPStatus.NOT_FOUND, "NOT FOUND", Headers())
                return inner(connection, request)

        return original(*args, process_request=process_request, **kwargs)

    ws_server.serve = serve
    try:
        yield
    finally:
        ws_server.serve = original
