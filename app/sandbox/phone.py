"""The compact phone layout: a style sheet for viser's mobile bottom sheet.

On a viewport at most 36em (576 CSS px) wide viser 1.1.1 shows its control panel as a
bottom sheet (``ControlPanel/BottomPanel.tsx``): fixed at the bottom right, 20em wide,
up to 60 % of the height, expanded, with no server API for its size (the panel
placement commands act on the desktop's dock surface and on standalone panels' mobile
sections, not on the sheet itself). Its tabs wrap on two rows and the fields are
truncated in 20em.

The sandbox adds one HTML element to the panel holding a ``<style>`` (HTML elements
are inserted as markup, so the rules apply to the page; nothing is executed) whose
rules apply only under viser's mobile breakpoint, i.e. per client, by its viewport:

- the sheet spans the full width and at most :data:`SHEET_FRACTION` of the height (it
  scrolls inside), leaving the top of the screen to the robot;
- the tab strip is one row (compact tabs, scrolled sideways if it still overflows);
- the button groups' buttons (viser's ``compact-xs``, 18 px high) are
  :data:`TOUCH_BUTTON` high, a size a finger hits (the Jog tab's ± buttons above all).

The rules select the sheet by the inline style viser gives it (``position: fixed`` and
``bottom: 0`` on a Mantine paper, its content box ``width: 20em``): they are tied to
this viser version's markup like :mod:`.viser_internals`; the phone test in
tests/test_browser.py measures the result in Chromium at 390×844.

:data:`SHEET_FRACTION` is also what :mod:`.viewport` keeps free of the robot in a
portrait view.
"""

from __future__ import annotations

from typing import Any

SHEET_FRACTION = 0.36  # of a phone's viewport height, at most, covered by the panel
MOBILE_BREAKPOINT = "36em"  # viser's (Mantine's xs): narrower shows the bottom sheet
TOUCH_BUTTON = "36px"  # a button's height on a phone (CSS px)

_SHEET = '.mantine-Paper-root[style*="position: fixed"][style*="bottom: 0"]'

PHONE_CSS = f"""<style>
@media (max-width: {MOBILE_BREAKPOINT}) {{
  {_SHEET} {{
    width: 100% !important;
    max-height: {100 * SHEET_FRACTION:.0f}% !important;
  }}
  {_SHEET} [style*="width: 20em"] {{ width: 100% !important; }}
  {_SHEET} .mantine-Tabs-list {{
    flex-wrap: nowrap !important;
    overflow-x: auto;
    scrollbar-width: none;
  }}
  {_SHEET} .mantine-Tabs-tab {{
    padding: 0.5em 0.45em !important;
    font-size: 0.8rem;
    flex-shrink: 0;
  }}
  {_SHEET} .mantine-Button-root[data-size="compact-xs"] {{
    --button-height: {TOUCH_BUTTON} !important;
    font-size: 0.9rem;
  }}
}}
</style>"""


def add_phone_layout(gui: Any) -> Any:
    """Add the phone style sheet to ``gui``'s root container (last, so that its empty
    element sits below everything); its handle."""
    return gui.add_html(PHONE_CSS, order=1e9)
