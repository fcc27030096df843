"""Who may connect, and what a client can reach: no file, no tunnel (issue 6).

The sandbox runs in-process (``isolate=False``) so an audit hook sees every file the
server process opens, lists or removes, and every outgoing connection, while crafted
client messages arrive through the websocket.
"""

from __future__ import annotations

import http.client
import sys
import threading

import pytest
from fake_planner import in_process_sandbox
from viser import _messages
from ws_client import WsClient, wait_until

PATHS = ("../../etc/passwd", "/etc/passwd", "file:///etc/passwd", "/tmp/space-teleop-pwned")
AUDITED = ("open", "os.", "shutil.", "subprocess.", "socket.connect", "urllib.")

_events: list[tuple[str, tuple]] = []
_recording = threading.Event()


def _audit(event: str, args: tuple) -> None:
    if _recording.is_set() and event.startswith(AUDITED):
        _events.append((event, args))


sys.addaudithook(_audit)  # cannot be removed: inert unless recording


@pytest.fixture(scope="module")
def sandbox(space_robot):
    sb = in_process_sandbox(space_robot)
    yield sb
    sb.stop()


def _input_handles(sandbox):
    return list(sandbox.server.gui._gui_input_handle_from_uuid.values())


def test_no_gui_element_can_carry_a_file_or_a_path(sandbox):
    """Only sliders, checkboxes, dropdowns, button groups and numeric text fields (each
    text input is a NumberField's: its text is only ever parsed as numbers): no upload
    button, no free text; every callback is the sandbox's own (guarded by its ClientGate)."""
    kinds = {type(h).__name__ for h in _input_handles(sandbox)}
    allowed = {
        "GuiSliderHandle",
        "GuiMultiSliderHandle",
        "GuiCheckboxHandle",
        "GuiDropdownHandle",
        "GuiTextHandle",
        "GuiButtonGroupHandle",
    }
    assert kinds <= allowed, kinds - allowed
    numeric = {
        id(field.handle)
        for field in (*sandbox.gui.numbers.values(), *sandbox.gui.limits.numbers.values())
    }
    texts = [h for h in _input_handles(sandbox) if type(h).__name__ == "GuiTextHandle"]
    assert texts and all(id(h) in numeric for h in texts), [h.label for h in texts]
    for handle in _input_handles(sandbox):
        for cb in handle._impl.update_cb:
            module = getattr(cb, "__module__", "") or ""
            qualname = getattr(cb, "__qualname__", "")
            assert module == "space_teleop.app.sandbox.gate", cb
            assert qualname.startswith("ClientGate.on."), cb


def _crafted_session(sandbox) -> None:
    """What a hostile browser might send: paths in every input, uploads, share requests."""
    with WsClient(sandbox.port) as ws:
        wait_until(lambda: sandbox.roles.clients, what="the client")
        for handle in _input_handles(sandbox):
            uuid = handle._impl.uuid
            for path in PATHS:
                ws.send(_messages.GuiUpdateMessage(uuid, {"value": path}))
            ws.send(_messages.GuiUpdateMessage(uuid, {"value": [PATHS[0]] * 2}))
            ws.send(_messages.GuiUpdateMessage(uuid, {"label": PATHS[1], "disabled": False}))
            ws.send(
                _messages.FileTransferStartUpload(
                    source_component_uuid=uuid,
                    transfer_uuid=f"t-{uuid}",
                    filename=PATHS[3],
                    mime_type="text/plain",
                    part_count=1,
                    size_bytes=5,
                )
            )
            ws.send(
                _messages.FileTransferPart(
                    source_component_uuid=uuid,
                    transfer_uuid=f"t-{uuid}",
                    part_index=0,
                    content=b"pwned",
                )
            )
        ws.send(_messages.ShareUrlRequest())
        ws.send(_messages.ShareUrlDisconnect())
        for name in ("/targets/ee", PATHS[0]):
            ws.drag(name, [(0.1, 0.2, 0.3)])
        ws.send_dict({"type": "GuiFormSubmitMessage", "uuid": PATHS[0]})
        ws.send_dict({"type": "CommandTriggerMessage", "uuid": PATHS[1]})
        steps = sandbox.loop.stats().steps
        wait_until(lambda: sandbox.loop.stats().steps > steps + 40, what="messages handled")


def test_no_client_message_reads_or_writes_a_file_or_opens_a_tunnel(sandbox, tmp_path):
    _crafted_session(sandbox)  # first pass: lazy imports happen here, not while recording
    wait_until(lambda: not sandbox.roles.clients, what="the first client gone")
    _events.clear()
    _recording.set()
    try:
        probe = threading.Thread(target=(tmp_path / "probe").write_text, args=("x",))
        probe.start()  # positive control: the hook sees a file opened in any thread
        probe.join()
        assert any(e == "open" and "probe" in str(a[0]) for e, a in _events), _events
        _events.clear()
        _crafted_session(sandbox)
        wait_until(lambda: not sandbox.roles.clients, what="the second client gone")
    finally:
        _recording.clear()
    touched = [(e, a) for e, a in _events if not _is_socket_io(e, a)]
    assert not touched, touched[:10]
    assert not (tmp_path.parent / "space-teleop-pwned").exists()
    assert sandbox.loop.running


def _is_socket_io(event: str, args: tuple) -> bool:
    """Loopback traffic of the test's own websocket clients is not file access."""
    if event == "socket.connect":
        address = args[1] if len(args) > 1 else None
        return isinstance(address, tuple) and address[0] in ("127.0.0.1", "::1", "localhost")
    return False


def test_share_url_requests_are_refused(sandbox):
    from viser import _messages as m

    handlers = sandbox.server._websock_server._incoming_handlers
    assert m.ShareUrlRequest not in handlers and m.ShareUrlDisconnect not in handlers
    assert sandbox.server.request_share_url() is None


@pytest.mark.parametrize(
    "path",
    ["/" + "a" * 256, "/assets/" + "b" * 300 + ".js", "/" + "%61" * 256, "/x" * 1500],
    ids=["segment-256", "segment-300", "encoded-256", "path-3000"],
)
def test_long_url_paths_are_not_found_not_a_server_error(sandbox, path):
    """viser's file server raised OSError (HTTP 500) on a segment over 255 characters;
    the sandbox answers 404, and the page is still served after."""
    for request, expected in ((path, 404), ("/", 200)):
        conn = http.client.HTTPConnection("127.0.0.1", sandbox.port, timeout=10)
        try:
            conn.request("GET", request)
            response = conn.getresponse()
            response.read()
        finally:
            conn.close()
        assert response.status == expected, request[:40]


@pytest.mark.parametrize(
    "path", ["/../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "//etc/passwd", "/..%2f..%2fetc"]
)
def test_http_paths_cannot_leave_the_client_folder(sandbox, path):
    conn = http.client.HTTPConnection("127.0.0.1", sandbox.port, timeout=10)
    try:
        conn.request("GET", path)
        response = conn.getresponse()
        body = response.read()
    finally:
        conn.close()
    assert response.status == 404
    assert b"root:" not in body
