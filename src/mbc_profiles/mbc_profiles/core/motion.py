"""What the command chain needs of any joint motion: the :class:`MotionProfile` protocol.

The myRIO command (:mod:`mbc_profiles.core.command`), the rig-limit check and the batch
engine take any object with these members, not one family's design. The paper's trapezoids
(:class:`mbc_profiles.core.profiles.ProfileDesign`), the shaped profiles
(:mod:`mbc_profiles.core.shapers`) and the smooth profiles
(:mod:`mbc_profiles.core.smooth_profiles`) all satisfy it.

Conventions (SI, as :mod:`mbc_profiles.core.profiles`): the move starts from rest at t = 0 and
ends at rest at θ_m at t = t_m; ω = 0 outside [0, t_m). The command is ω sampled at each
control tick t_k = k / f_c and held for one period (zero-order hold), so a profile whose
command should be the exact cell average of θ(t) over [t_k, t_k+1) returns that average from
``omega_radps`` (a recorded joint trajectory does).
"""

from __future__ import annotations

from typing import Protocol

from numpy.typing import ArrayLike

from mbc_profiles.core.profiles import Feasibility, FloatArray


class MotionProfile(Protocol):
    """A point-to-point joint move the rig can be commanded to make."""

    @property
    def theta_m_rad(self) -> float:
        """Angle moved, rad."""
        ...

    @property
    def t_m_s(self) -> float:
        """Motion time: ω = 0 from t_m on, s."""
        ...

    @property
    def feasibility(self) -> Feasibility:
        """Whether the profile exists as designed, and every reason why not."""
        ...

    @property
    def feasible(self) -> bool: ...

    @property
    def omega_max_radps(self) -> float:
        """The signed joint speed of largest magnitude, rad/s (for the command range check)."""
        ...

    @property
    def peak_abs_alpha_radps2(self) -> float:
        """Largest |α| of the motion, rad/s² (for the torque checks)."""
        ...

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        """Joint speed ω(t), rad/s."""
        ...

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        """Joint angle θ(t), rad."""
        ...
