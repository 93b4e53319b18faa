"""The road load the estimators learn, as the health and economy monitors use it: the wheel force that
holds an acceleration at a speed on a grade."""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.80665


@dataclass(frozen=True)
class RoadLoad:
    mass_kg: float
    c1_n: float
    c2_n_per_mps: float
    c3_n_per_mps2: float
    # The accelerometer offset estimate the published grade had taken out when these were learned: a
    # C1 learned then holds the rest of the offset (see fume_agent/health/force_balance.py).
    accel_offset_mps2: float = 0.0

    def force(
        self,
        speed_mps: float,
        grade: float = 0.0,
        accel_mps2: float = 0.0,
        rotating_kg: float = 0.0,
        accel_offset_mps2: float = 0.0,
    ) -> float:
        """Wheel force (N) that holds ``accel_mps2`` at ``speed_mps`` on ``grade``: the truck, plus its
        wheels' equivalent mass ``rotating_kg`` under acceleration, on a grade published with the offset
        estimate ``accel_offset_mps2`` taken out."""
        gravity = G * math.sin(math.atan(grade)) + accel_offset_mps2 - self.accel_offset_mps2
        return (
            (self.mass_kg + rotating_kg) * accel_mps2
            + self.c1_n
            + self.c2_n_per_mps * speed_mps
            + self.c3_n_per_mps2 * speed_mps * speed_mps
            + self.mass_kg * gravity
        )
