"""Every profile type the package builds is a MotionProfile the command chain accepts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mbc_plant.core.rig import Rig
from mbc_profiles.core.command import check_rig_limits, command_batch
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import modification_3, trapezoid
from mbc_profiles.core.shapers import SHAPERS, ShapedProfile
from mbc_profiles.core.smooth_profiles import CycloidalProfile, PolynomialProfile, s_curve

THETA_M = math.radians(60.0)
T_M = 1.0


def _profiles() -> dict[str, MotionProfile]:
    # The annotations are the static half of this test: mypy checks each type against the
    # protocol.
    zvd = SHAPERS["ZVD"](6.85, 0.02)
    base = trapezoid(theta_m_rad=THETA_M, t_a_s=0.3, t_c_s=T_M - zvd.duration_s - 0.6,
                     t_d_s=0.3)
    shaped: MotionProfile = ShapedProfile(base=base, shaper=zvd)
    m3: MotionProfile = modification_3(theta_m_rad=THETA_M, t_m_s=T_M, f1_hz=6.839, r_z=1.0,
                                       zeta=0.1)
    poly: MotionProfile = PolynomialProfile(theta_m_rad=THETA_M, t_m_s=T_M)
    cyc: MotionProfile = CycloidalProfile(theta_m_rad=THETA_M, t_m_s=T_M)
    scurve: MotionProfile = s_curve(theta_m_rad=THETA_M, t_m_s=T_M, t_j_s=1 / 6.85,
                                    accel_fraction=0.5, cruise_fraction=0.3)
    return {"shaped": shaped, "M3": m3, "poly": poly, "cycloidal": cyc, "s-curve": scurve}


@pytest.mark.parametrize("name", sorted(_profiles()))
def test_every_profile_gives_a_command_whose_area_is_its_angle(name: str) -> None:
    profile = _profiles()[name]
    rig = Rig()
    check = check_rig_limits(profile, j_load_kgm2=0.01, rig=rig)
    assert check.feasible, check.feasibility.reason
    command = command_batch(profile, rig=rig, t_r_s=0.5)
    # The command holds ω(t_k) for one period: its area is a Riemann sum of ω over [0, t_m],
    # within one period's change of ω of θ_m.
    area = float(np.sum(command.omega_radps)) / rig.control_rate_hz
    assert area == pytest.approx(THETA_M, abs=profile.peak_abs_alpha_radps2 * 1e-6 * T_M)
    assert command.omega_radps[-1] == 0.0
    # The peak command the check reports is the profile's peak speed through the drive.
    assert check.peak_command_v == pytest.approx(
        profile.omega_max_radps * rig.gearbox.ratio / rig.servo.rad_per_s_per_volt)
