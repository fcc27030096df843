"""Communication delay and the predictive display (issue #15), GUI-free.

- :mod:`.model`: the simulated link (uplink for commands, downlink for telemetry):
  delays, jitter, drops, presets;
- :mod:`.predictor`: the phantom robot, the loop's own law run ahead on the
  operator's commands from the last telemetry;
- :mod:`.session`: robot, link and predictor stepped together in simulated time
  (tests, a later ``simulate --delay``);
- :mod:`.options`: the command-line options (``--delay``, ``--delay-up``, ...).

Only the link model is imported here (no planner); import :mod:`.predictor` and
:mod:`.session` for the rest.
"""

from .model import (
    PRESET_NAMES,
    PRESETS,
    Channel,
    ChannelSettings,
    Link,
    LinkPreset,
    LinkSettings,
    LinkSettingsError,
    Packet,
    preset,
)

__all__ = [
    "PRESETS",
    "PRESET_NAMES",
    "Channel",
    "ChannelSettings",
    "Link",
    "LinkPreset",
    "LinkSettings",
    "LinkSettingsError",
    "Packet",
    "preset",
]
