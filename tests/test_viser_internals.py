"""viser's private internals that the sandbox uses (app/sandbox/viser_internals.py) are
there, in the viser version range pyproject.toml pins; fails loudly otherwise."""

from __future__ import annotations

import re
from importlib.metadata import version
from pathlib import Path

import pytest
import viser
from viser import _messages
from viser.extras import ViserUrdf
from ws_client import WsClient, wait_until

from space_teleop.app.sandbox import viser_internals as vi
from space_teleop.app.sandbox.net import free_port
from space_teleop.app.sandbox.scene import UrdfPoser, load_urdf

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def _release(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", text)[:3])


def test_installed_viser_is_in_the_pinned_range():
    lo, hi = vi.VISER_RANGE
    pin = re.search(r'"viser>=([\d.]+),<([\d.]+)"', PYPROJECT.read_text())
    assert pin is not None, "pyproject.toml no longer pins viser as >=X,<Y"
    assert (pin[1], pin[2]) == (lo, hi), "pyproject's viser pin and VISER_RANGE differ"
    installed = version("viser")
    assert _release(lo) <= _release(installed) < _release(hi), (
        f"viser {installed} is outside {lo} … <{hi}, the range whose private internals "
        "app/sandbox/viser_internals.py was written for: check them, then move the pin"
    )


@pytest.fixture(scope="module")
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield srv
    srv.stop()


def test_every_private_name_still_exists(server, space_robot):
    handle = server.gui.add_slider("probe", 0.0, 1.0, 0.1, 0.5)
    gizmo = server.scene.add_transform_controls("/probe_gizmo")
    vis = ViserUrdf(server, load_urdf(space_robot), root_node_name="/probe")
    objects = {
        "viser": viser,
        "viser._messages": _messages,
        "ViserServer": server,
        "WebsockServer": getattr(server, "_websock_server", None),
        "GuiApi": server.gui,
        "GuiInputHandle": handle,
        "_GuiHandleState": getattr(handle, "_impl", None),
        "TransformControlsHandle": gizmo,
        "_TransformControlsState": getattr(gizmo, "_impl", None),
        "ViserUrdf": vis,
    }
    assert set(objects) == set(vi.PRIVATE_NAMES)
    missing = [
        f"{owner}.{name}"
        for owner, names in vi.PRIVATE_NAMES.items()
        for name in names
        if not hasattr(objects[owner], name)
    ]
    assert not missing, f"viser {viser.__version__} lacks {missing}: update viser_internals.py"


def test_the_internals_still_do_their_job(server, space_robot):
    handle = server.gui.add_slider("restored", 0.0, 1.0, 0.1, 0.5)
    handle._impl.value = "corrupted"
    vi.restore_value(handle, 0.3)
    assert handle.value == 0.3
    assert vi.input_handle(server, vi.handle_uuid(handle)) is handle
    sent = []
    websock = server._websock_server
    original = websock.queue_message
    websock.queue_message = sent.append  # what would go to every client
    try:
        vi.resend_value(handle)
        gizmo = server.scene.add_transform_controls("/resent", position=(1.0, 2.0, 3.0))
        vi.resend_pose(gizmo)
    finally:
        websock.queue_message = original
    assert sent[0].updates == {"value": 0.3}
    assert [type(m).__name__ for m in sent[-2:]] == ["SetPositionMessage", "SetOrientationMessage"]
    assert tuple(sent[-2].position) == (1.0, 2.0, 3.0)
    opened = []
    vi.on_websocket_open(server, lambda client_id, conn: opened.append(conn))
    with WsClient(server.get_port()):
        wait_until(lambda: opened, what="the connection callback")
    assert hasattr(opened[0], "recv") and hasattr(opened[0].protocol, "max_message_size")
    vi.remove_share_url_handlers(server)
    handlers = server._websock_server._incoming_handlers
    assert _messages.ShareUrlRequest not in handlers
    vis = ViserUrdf(server, load_urdf(space_robot), root_node_name="/posed")
    joints, frames, names = vi.urdf_joint_frames(vis)
    assert len(joints) == len(frames) and set(space_robot.joint_names) <= set(names)
    poser = UrdfPoser(vis, space_robot)
    assert poser._items, "UrdfPoser fell back to update_cfg: viser's joint frames changed"
