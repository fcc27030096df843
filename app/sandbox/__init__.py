"""The browser sandbox: a viser server showing the robot, driven by the control loop.

- :mod:`.server`: ``space-teleop serve`` and :class:`Sandbox` (loop + viser + publisher);
- :mod:`.panel`: :class:`~.panel.SandboxGui`, the tabs and their callbacks;
- :mod:`.scene`: the 3-D scene (robot posed from ``q``, gizmos, trail, markers);
- :mod:`.publisher`: the 30 Hz refresh from the loop's snapshots, and its formatting;
- :mod:`.inbound`: the gate every client message passes before viser sees it;
- :mod:`.gate`: between a browser and the loop (guard, role check, notifications);
- :mod:`.roles`: driver and spectators; :mod:`.net`: ports;
- :mod:`.viser_internals`: every use of viser's private internals.
"""

from .server import Sandbox

__all__ = ["Sandbox"]
