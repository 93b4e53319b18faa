"""What the agent is told about the truck it is installed in: the few numbers no bus carries.

A real installation is configured per vehicle type: driveline efficiency (tractive force from engine
power), the rotating mass of wheels, axles and driveline referred to the road (J_w / r², which the
force balance sees as extra mass), and a prior for the mass. Engine inertia is not here: the engine
publishes it in EC1 (SPN 1794).
"""

from __future__ import annotations

from fume_agent.pipeline import AgentConfig
from fume_hil.errors import InputError

# Wheel rotating mass = J_w / r²: LMTV 80 kg·m² / 0.565² m, MRAP 98 / 0.584², Class 8 210 / 0.506².
# Tyre C_rr from the tyre class (vehicle-facts.md): military 395/85R20 on pavement 0.008-0.012, Class 8
# on-road (SmartWay) 0.0055-0.0065; one sigma is half the range.
INSTALLATIONS: dict[str, AgentConfig] = {
    "lmtv": AgentConfig(
        driveline_efficiency=0.90,
        wheel_rotating_mass_kg=250.6,
        prior_mass_kg=9_100.0,
        tyre_crr=0.010,
        tyre_crr_sigma=0.002,
    ),
    "mrap": AgentConfig(
        driveline_efficiency=0.88,
        wheel_rotating_mass_kg=287.3,
        prior_mass_kg=13_600.0,
        tyre_crr=0.010,
        tyre_crr_sigma=0.002,
    ),
    "class8": AgentConfig(
        driveline_efficiency=0.97,
        wheel_rotating_mass_kg=820.2,
        prior_mass_kg=23_400.0,
        tyre_crr=0.006,
        tyre_crr_sigma=0.0005,
    ),
}


def installation(vehicle: str) -> AgentConfig:
    try:
        return INSTALLATIONS[vehicle]
    except KeyError:
        known = ", ".join(sorted(INSTALLATIONS))
        raise InputError("--vehicle", f"no installation {vehicle!r} (known: {known})") from None
