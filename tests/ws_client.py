"""A minimal viser websocket client for tests: what a browser sends, without a browser.

It speaks viser's wire protocol (subprotocol ``viser-v<version>``, client → server
messages as msgpack maps with a ``type`` field) and drains what the server sends on a
background thread, so the server never waits on it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import viser
import zstandard
from viser import _messages
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect


class WsClient:
    """One fake browser connected to ``ws://127.0.0.1:port``."""

    def __init__(self, port: int, timeout: float = 20.0, *, keep: int = 0) -> None:
        """``keep``: decode what the server sends and keep its latest ``keep`` messages
        (dicts, in :attr:`messages`)."""
        self.keep = keep
        self.messages: list[dict[str, Any]] = []
        self.bytes_received = 0
        self.closed_code: int | None = None
        self._zstd = zstandard.ZstdDecompressor()
        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
            open_timeout=timeout,
            close_timeout=2.0,
        )
        self.received = 0  # messages received (bytes frames)
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()
        self.send_camera()  # viser registers a client (on_client_connect) on its first camera

    def send_camera(self) -> None:
        self.send(
            _messages.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(1.2, -5.6, 3.0),
                fov=1.0,
                near=0.01,
                far=100.0,
                image_height=480,
                image_width=640,
                look_at=(1.9, 0.0, 0.3),
                up_direction=(0.0, 0.0, 1.0),
            )
        )

    def _drain(self) -> None:
        try:
            while True:
                frame = self.ws.recv()
                self.received += 1
                self.bytes_received += len(frame)
                if self.keep:
                    self._decode(frame)  # type: ignore[arg-type]
        except ConnectionClosed as exc:
            self.closed_code = exc.rcvd.code if exc.rcvd is not None else None
        except (OSError, RuntimeError):
            return

    def _decode(self, frame: bytes) -> None:
        """viser's frame: 8-byte sizes, zstd-compressed msgpack, then binary buffers."""
        size = int.from_bytes(frame[8:16], "little")
        inner = msgspec.msgpack.decode(self._zstd.decompress(frame[16 : 16 + size]))
        self.messages.extend(inner["messages"])
        del self.messages[: -self.keep]

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [m for m in list(self.messages) if m.get("type") == kind]

    def send(self, message: _messages.Message) -> None:
        self.send_raw(msgspec.msgpack.encode(message.as_serializable_dict()))

    def send_dict(self, payload: dict[str, Any]) -> None:
        self.send_raw(msgspec.msgpack.encode(payload))

    def send_raw(self, data: bytes) -> None:
        self.ws.send(data)

    def drag(self, name: str, positions: list[tuple[float, ...]], *, end: bool = True) -> None:
        """A gizmo drag: start, one update per position (identity rotation), end."""
        self.send(_messages.TransformControlsDragStartMessage(name=name))
        for p in positions:
            self.send(
                _messages.TransformControlsUpdateMessage(
                    name=name, wxyz=(1.0, 0.0, 0.0, 0.0), position=tuple(float(v) for v in p)
                )
            )
        if end:
            self.send(_messages.TransformControlsDragEndMessage(name=name))

    def close(self) -> None:
        self.ws.close()
        self._reader.join(5.0)

    def __enter__(self) -> WsClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wait_until(condition: Callable[[], Any], timeout: float = 10.0, what: str = "") -> Any:
    """Poll ``condition`` until it is truthy (returned) or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what or condition}")
        time.sleep(0.02)
