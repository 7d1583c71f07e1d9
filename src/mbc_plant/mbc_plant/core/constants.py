"""Physical constants: the one place each is defined."""

from __future__ import annotations

import math

STANDARD_GRAVITY_MPS2 = 9.80665
"""Standard acceleration of gravity (CGPM 1901), m/s²; also the accelerometer's 'g'."""

RPM_TO_RAD_PER_S = 2.0 * math.pi / 60.0
"""One revolution per minute in rad/s."""
