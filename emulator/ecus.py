"""Virtual ECUs: each parameter group built from the vehicle state, with sensor noise, J1939 quantization
and not-available codes, encoded with cantools from the project's DBC.

Every signal the DBC defines for a group is sent: from a source below when the truck has one, as
not-available (all ones) when it does not, the way real ECUs fill the parameters they lack.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import cantools
import numpy as np

from bus_profiles import BusProfile, load_database
from fume_hil.j1939.ids import frame_id
from fume_hil.j1939.raw import not_available, valid_max

G = 9.80665
State = Mapping[str, float]
Source = Callable[[State], float | None]


def _switch(condition: bool) -> float:
    return 1.0 if condition else 0.0


# Physical value of each signal the emulated truck has, from its state (plant outputs plus driver and
# road). Anything missing here goes out as not available.
SOURCES: dict[str, Source] = {
    # EEC1
    "EngineTorqueMode": lambda s: 1.0 if s["accel_pedal"] > 0.01 else 0.0,
    "DriversDemandEnginePctTorque": lambda s: s["driver_demand_pct"],
    "ActualEnginePctTorque": lambda s: s["indicated_torque_pct"],
    "EngineSpeed": lambda s: s["engine_speed_rpm"],
    "EngineStarterMode": lambda s: 0.0,
    "EngineDemandPctTorque": lambda s: s["indicated_torque_pct"],
    # EEC2
    "AccelPedal1LowIdleSwitch": lambda s: _switch(s["accel_pedal"] < 0.02),
    "AccelPedalKickdownSwitch": lambda s: _switch(s["accel_pedal"] > 0.98),
    "AccelPedalPosition1": lambda s: 100.0 * s["accel_pedal"],
    "EnginePctLoadAtCurrentSpeed": lambda s: max(
        0.0, 100.0 * s["indicated_torque_pct"] / max(s["max_available_pct"], 1.0)
    ),
    "ActualMaxAvailableEnginePctTorque": lambda s: s["max_available_pct"],
    # EEC3
    "NominalFrictionPctTorque": lambda s: s["friction_torque_pct"],
    # CCVS1
    "ParkingBrakeSwitch": lambda s: 0.0,
    "WheelBasedVehicleSpeed": lambda s: 3.6 * s["speed_mps"],
    "CruiseControlActive": lambda s: 0.0,
    "CruiseControlEnableSwitch": lambda s: 0.0,
    "BrakeSwitch": lambda s: _switch(s["brake_pedal"] > 0.01),
    "CruiseControlStates": lambda s: 0.0,
    # ETC1
    "TransDrivelineEngaged": lambda s: 1.0,
    "TorqueConverterLockupEngaged": lambda s: s["lockup_engaged"],
    "TransShiftInProcess": lambda s: s["shift_in_progress"],
    "TransOutputShaftSpeed": lambda s: (
        s["speed_mps"] / s["wheel_radius_m"] * s["final_drive"] * 60 / (2 * math.pi)
    ),
    "TransInputShaftSpeed": lambda s: s["engine_speed_rpm"] if s["lockup_engaged"] else None,
    # ETC2
    "TransSelectedGear": lambda s: s["gear"],
    "TransActualGearRatio": lambda s: s["gear_ratio"],
    "TransCurrentGear": lambda s: s["gear"],
    # EBC1
    "ASREngineControlActive": lambda s: 0.0,
    "ASRBrakeControlActive": lambda s: 0.0,
    "ABSActive": lambda s: 0.0,
    "EBSBrakeSwitch": lambda s: _switch(s["brake_pedal"] > 0.01),
    "BrakePedalPosition": lambda s: 100.0 * s["brake_pedal"],
    "ABSFullyOperational": lambda s: 1.0,
    # LFE1
    "EngineFuelRate": lambda s: s["fuel_rate_lph"],
    "EngineInstantaneousFuelEconomy": lambda s: (
        min(125.0, 3.6 * s["speed_mps"] / s["fuel_rate_lph"]) if s["fuel_rate_lph"] > 0.05 else None
    ),
    "EngineAverageFuelEconomy": lambda s: (
        min(125.0, s["distance_m"] / 1000.0 / s["fuel_used_l"]) if s["fuel_used_l"] > 0.01 else None
    ),
    # VDC2: a chassis accelerometer measures specific force, so gravity along the slope shows up in it.
    "SteeringWheelAngle": lambda s: 0.0,
    "YawRate": lambda s: 0.0,
    "LateralAcceleration": lambda s: 0.0,
    "LongitudinalAcceleration": lambda s: s["accel_mps2"] + G * math.sin(math.atan(s["grade"])),
    # EC1: the engine's published map: idle, four points of the full-load curve, high idle, reference.
    "EngineSpeedAtIdlePoint1": lambda s: s["idle_rpm"],
    "EnginePctTorqueAtIdlePoint1": lambda s: 100.0 * s["wot_nm_1"] / s["ref_torque_nm"],
    "EngineSpeedAtHighIdlePoint6": lambda s: s["governed_rpm"] + 150.0,
    "EngineReferenceTorque": lambda s: s["ref_torque_nm"],
    **{f"EngineSpeedAtPoint{k}": (lambda s, k=k: s[f"wot_rpm_{k}"]) for k in range(2, 6)},
    **{
        f"EnginePctTorqueAtPoint{k}": (lambda s, k=k: 100.0 * s[f"wot_nm_{k}"] / s["ref_torque_nm"])
        for k in range(2, 6)
    },
}


# Parameters whose resolution a second SPN extends: EEC1 percent torque (1 %) + SPN 4154 (1/8 %).
FRACTIONAL_EXTENSIONS = {"ActualEnginePctTorqueFrac": "ActualEnginePctTorque"}


def _split_fraction(raw_value: float) -> tuple[int, int]:
    """Whole 1 % steps and 1/8 % steps of a non-negative raw percent (SPN 513 + SPN 4154)."""
    eighths = min(max(round(raw_value * 8), 0), 250 * 8)
    return eighths // 8, eighths % 8


@dataclass(frozen=True)
class _SignalCodec:
    name: str
    source: Source | None
    start: int
    scale: float
    offset: float
    na_raw: int
    max_raw: int
    sigma: float


class GroupEncoder:
    """Builds the data bytes of one parameter group from the state.

    The layout comes from the cantools message; packing is precompiled from it (every signal of the
    project's DBC is little-endian and unsigned), with the bits no signal covers set to 1 exactly as
    ``Message.encode(..., padding=True)`` does, at a fraction of its cost per frame.
    """

    def __init__(self, message: cantools.database.Message, sensor_sigma: Mapping[str, float]) -> None:
        self.message = message
        for signal in message.signals:
            if signal.byte_order != "little_endian" or signal.is_signed or signal.is_float:
                raise ValueError(f"{message.name}.{signal.name}: only little-endian unsigned signals pack")
        self.codecs = [
            _SignalCodec(
                signal.name,
                SOURCES.get(signal.name),
                signal.start,
                float(signal.scale),
                float(signal.offset),
                not_available(signal.length),
                valid_max(signal.length),
                sensor_sigma.get(signal.name, 0.0),
            )
            for signal in message.signals
        ]
        covered = 0
        for signal in message.signals:
            covered |= ((1 << signal.length) - 1) << signal.start
        self._padding = ((1 << (8 * message.length)) - 1) & ~covered
        names = {signal.name for signal in message.signals}
        self._fractions = [pair for pair in FRACTIONAL_EXTENSIONS.items() if set(pair) <= names]

    def raw_values(self, state: State, rng: np.random.Generator) -> dict[str, int]:
        raws: dict[str, int] = {}
        measured: dict[str, float] = {}
        for codec in self.codecs:
            value = codec.source(state) if codec.source is not None else None
            if value is None or not math.isfinite(value):
                raws[codec.name] = codec.na_raw
                continue
            if codec.sigma:
                value += codec.sigma * rng.standard_normal()
            measured[codec.name] = value
            raw = round((value - codec.offset) / codec.scale)
            raws[codec.name] = min(max(raw, 0), codec.max_raw)
        for fraction, whole in self._fractions:
            if whole in measured:
                raws[whole], raws[fraction] = _split_fraction(measured[whole] + 125.0)
        return raws

    def encode(self, state: State, rng: np.random.Generator) -> bytes:
        raws = self.raw_values(state, rng)
        word = self._padding
        for codec in self.codecs:
            word |= raws[codec.name] << codec.start
        return word.to_bytes(self.message.length, "little")


@dataclass(frozen=True)
class PeriodicGroup:
    name: str
    pgn: int
    source_address: int
    arbitration_id: int
    period_s: float
    phase_s: float
    length: int
    encoder: GroupEncoder


def build_groups(profile: BusProfile) -> list[PeriodicGroup]:
    """The periodic groups of a bus profile, phased so that groups of one period do not all collide."""
    database = load_database()
    sigmas = {name: sensor.noise_sigma for name, sensor in profile.sensors.items()}
    groups = []
    for index, (name, entry) in enumerate(sorted(profile.messages.items())):
        message = database.get_message_by_name(name)
        pgn = (message.frame_id >> 8) & 0x3FFFF
        address = profile.ecus[entry.ecu].address
        # Spread start times over the first period in 10 ms steps, as independent ECUs would be.
        slots = max(1, round(entry.period_s / 0.01))
        phase = (index * 3 % slots) * 0.01
        groups.append(
            PeriodicGroup(
                name,
                pgn,
                address,
                frame_id(pgn, address, entry.priority),
                entry.period_s,
                phase,
                message.length,
                GroupEncoder(message, sigmas),
            )
        )
    return groups


def address_claim(name: int, address: int) -> tuple[int, bytes]:
    """Address Claimed (PGN 60928) to global: the 64-bit NAME, little-endian."""
    return frame_id(0xEE00, address, 6), name.to_bytes(8, "little")


def ecu_name(function: int, identity: int, industry_group: int = 1, arbitrary_capable: bool = False) -> int:
    """A J1939-81 NAME: identity (21 bits), manufacturer code 0 (unassigned), function, on-highway group."""
    return (
        (identity & 0x1FFFFF)
        | (function & 0xFF) << 40
        | (industry_group & 0x7) << 60
        | int(arbitrary_capable) << 63
    )
