"""The display topics' rows of the plant's and the controller's parameter tables
(maglev_ros.parameters; the topics: maglev_ros.display)."""

from __future__ import annotations

from maglev_description import scene
from maglev_ros.parameters import STARTUP, Parameter

ENABLED, MAGNIFICATION, RATE = "display.enabled", "display.magnification", "display.rate_hz"
#: The rows a node may change at run time.
RUNTIME = (ENABLED, MAGNIFICATION)


def rows(what: str):
    """The three rows for a node whose display topics show ``what``."""
    return [
        Parameter(ENABLED, True, f"publish the display topics ({what}) at display.rate_hz, "
                  "after the loop's messages; false: none (run time)"),
        Parameter(MAGNIFICATION, scene.MAGNIFICATION, "the body's displacement and rotation "
                  "from the nominal pose are drawn magnified by this factor (run time)",
                  low=0.0, low_open=True),
        Parameter(RATE, scene.DISPLAY_RATE_HZ, "the display topics' rate: one message every "
                  "round(rate_hz / display.rate_hz) loop cycles, on the loop's time",
                  unit="Hz", low=0.0, low_open=True, when=STARTUP),
    ]
