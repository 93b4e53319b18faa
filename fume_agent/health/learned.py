"""What the health monitor has learned about the truck while healthy, for checkpoints.

A monitor started from nothing judges nothing for its first quarter of an hour of driving: the fuel
map, the oil law and the force balance's reference are learned first, then each channel calibrates.
An agent restarted from a checkpoint keeps all of that, so it watches from its first block:

- the models: the nominal-friction map, the fuel map, the oil-pressure law;
- the force balance's reference road load, the loads it may move to next (the lag, see monitor.py),
  the samples its calibration was re-judged on, and the payload-change count it was learned for (a
  payload change the resumed estimator reports restarts it, as in one run);
- each channel's calibration (see :class:`~fume_agent.health.channel.Calibration`).

Not kept: signals in flight, blocks half summed and the CUSUMs' evidence, whose times belong to the
process that gathered them, nor whether the engine was warm (it may have cooled since).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fume_agent.estimators.road_load import RoadLoad
from fume_agent.health.channel import Calibration
from fume_agent.health.force_balance import ForceSample
from fume_agent.health.fuel import FuelMap
from fume_agent.health.thermal import OilPressureLaw
from fume_agent.signals import SpeedMap
from fume_agent.state_json import finite_array, finite_number, optional_number

# (valid excitation when the estimator had it, the road load, its mass and C1 standard deviations)
LaggedLoad = tuple[float, RoadLoad, np.ndarray]


@dataclass(frozen=True)
class ForceBalanceReference:
    road_load: RoadLoad | None
    lagged: tuple[LaggedLoad, ...]
    calibration_inputs: tuple[ForceSample, ...]
    reference_excitation_s: float  # −inf: none taken yet
    payload_changes: float
    excitation_at_change_s: float


@dataclass(frozen=True)
class HealthLearned:
    reference_torque_nm: float | None
    engine_inertia_kgm2: float
    friction_map: SpeedMap
    fuel_map: FuelMap
    oil_law: OilPressureLaw
    force_balance: ForceBalanceReference
    channels: dict[str, Calibration]


def to_json(learned: HealthLearned) -> dict[str, Any]:
    reference = learned.force_balance
    return {
        "reference_torque_nm": learned.reference_torque_nm,
        "engine_inertia_kgm2": learned.engine_inertia_kgm2,
        "friction_map": learned.friction_map.to_json(),
        "fuel_map": learned.fuel_map.to_json(),
        "oil_law": learned.oil_law.to_json(),
        "force_balance": {
            "road_load": None if reference.road_load is None else _load_to_json(reference.road_load),
            "lagged": [
                [excitation, _load_to_json(load), sigma.tolist()]
                for excitation, load, sigma in reference.lagged
            ],
            "calibration_inputs": [list(sample) for sample in reference.calibration_inputs],
            "reference_excitation_s": (
                None if math.isinf(reference.reference_excitation_s) else reference.reference_excitation_s
            ),
            "payload_changes": reference.payload_changes,
            "excitation_at_change_s": reference.excitation_at_change_s,
        },
        "channels": {name: calibration.to_json() for name, calibration in learned.channels.items()},
    }


def from_json(body: Any, channel_names: tuple[str, ...]) -> HealthLearned:
    """What :func:`to_json` wrote; ValueError naming the part (``health.<part>: ...``) when it is not."""
    part = "health"
    try:
        if not isinstance(body, dict):
            raise ValueError("expected an object")
        part = "health.friction_map"
        friction_map = SpeedMap.from_json(body["friction_map"])
        part = "health.fuel_map"
        fuel_map = FuelMap.from_json(body["fuel_map"])
        part = "health.oil_law"
        oil_law = OilPressureLaw.from_json(body["oil_law"])
        part = "health.force_balance"
        force_balance = _reference_from_json(body["force_balance"])
        part = "health.channels"
        channels = body["channels"]
        if not isinstance(channels, dict) or set(channels) != set(channel_names):
            raise ValueError(f"expected one of each of {', '.join(channel_names)}")
        calibrations = {}
        for name in channel_names:
            part = f"health.channels.{name}"
            calibrations[name] = Calibration.from_json(channels[name])
        part = "health"
        torque = optional_number(body["reference_torque_nm"])
        if torque is not None and torque <= 0:
            raise ValueError("reference_torque_nm must be positive")
        return HealthLearned(
            torque,
            finite_number(body["engine_inertia_kgm2"]),
            friction_map,
            fuel_map,
            oil_law,
            force_balance,
            calibrations,
        )
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{part}: missing or malformed ({err!s})") from None


def _reference_from_json(body: dict[str, Any]) -> ForceBalanceReference:
    road_load = body["road_load"]
    lagged = tuple(
        (finite_number(excitation), _load_from_json(load), finite_array(sigma, (2,)))
        for excitation, load, sigma in body["lagged"]
    )
    inputs = finite_array(body["calibration_inputs"], (None, len(ForceSample._fields)))
    reference_excitation = optional_number(body["reference_excitation_s"])
    return ForceBalanceReference(
        None if road_load is None else _load_from_json(road_load),
        lagged,
        tuple(ForceSample(*row) for row in inputs.tolist()),
        -math.inf if reference_excitation is None else reference_excitation,
        finite_number(body["payload_changes"]),
        finite_number(body["excitation_at_change_s"]),
    )


def _load_to_json(load: RoadLoad) -> list[float]:
    return [
        float(load.mass_kg),
        float(load.c1_n),
        float(load.c2_n_per_mps),
        float(load.c3_n_per_mps2),
        float(load.accel_offset_mps2),
    ]


def _load_from_json(values: Any) -> RoadLoad:
    mass, c1, c2, c3, offset = finite_array(values, (5,)).tolist()
    if mass <= 0:
        raise ValueError("a road load's mass must be positive")
    return RoadLoad(mass, c1, c2, c3, offset)
