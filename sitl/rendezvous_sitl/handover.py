"""Where an aircraft is handed over to the GCS when it is to be "loitering at its start":
the geometry the ArduPlane harness (harness.py) flies a real ArduPlane into and the stub's
`--handover loiter` starts in, in one place.

A clockwise loiter passes through the start position P at the start course psi when its
centre lies one flown radius to the right of the course at P: the course's unit vector in
ENU is (sin psi, cos psi), its right-hand normal (cos psi, -sin psi).
"""

from __future__ import annotations

import math

# NAV_LOITER_UNLIM radius commanded (m) and the take-off altitude (m above home, at most
# TAKEOFF_FRACTION of the loiter's height) of the hand-over mission [home, NAV_TAKEOFF,
# NAV_LOITER_UNLIM]; the loiter is item LOITER_SEQ.
LOITER_CMD_M = 100.0
TAKEOFF_ALT_M = 40.0
TAKEOFF_FRACTION = 0.8
TAKEOFF_PITCH_DEG = 15.0
LOITER_SEQ = 2


def centre(position_xy: tuple[float, float], heading_deg: float, radius: float) -> tuple[float, float]:
    """The centre of the clockwise circle of `radius` through `position_xy` at `heading_deg`."""
    x, y = position_xy
    psi = math.radians(heading_deg)
    return x + radius * math.cos(psi), y - radius * math.sin(psi)


def takeoff_alt(loiter_rel_alt: float) -> float:
    return min(TAKEOFF_ALT_M, TAKEOFF_FRACTION * loiter_rel_alt)
