"""The sample columns a CSV header or a YAML sample's keys name, and the samples they make."""

from __future__ import annotations

from collections.abc import Sequence

from mbc_profiles.core.trajectory import TrajectorySamples, position_samples, speed_samples

COLUMN_SETS: tuple[tuple[str, ...], ...] = (
    ("t_s", "theta_rad"),
    ("t_s", "theta_rad", "omega_radps"),
    ("t_s", "theta_rad", "omega_radps", "alpha_radps2"),
    ("t_s", "omega_radps"),
)
"""The accepted columns, in order: angle (linear), with speed (cubic), with acceleration too
(quintic), or speed alone (ω linear, θ its integral). SI units: s, rad, rad/s, rad/s²."""


def columns_text(sep: str = ",") -> str:
    """The accepted column sets for messages: 't_s,theta_rad; …'."""
    return "; ".join(sep.join(c) for c in COLUMN_SETS)


def samples_from_columns(names: tuple[str, ...], columns: Sequence[Sequence[float]], *,
                         source: str) -> TrajectorySamples:
    """The samples of one accepted column set (raises TrajectoryError naming the column)."""
    data = dict(zip(names, columns, strict=True))
    if "theta_rad" not in data:
        return speed_samples(data["t_s"], data["omega_radps"], source=source)
    return position_samples(data["t_s"], data["theta_rad"], velocities=data.get("omega_radps"),
                            accelerations=data.get("alpha_radps2"), source=source,
                            names=("theta_rad", "omega_radps", "alpha_radps2"))
