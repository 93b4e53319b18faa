"""The decoded vehicle state: one layer, fed once per decoded group, that the estimation pipeline, the
health monitor and the economy monitor all read instead of keeping their own copies of the bus.

For every group it holds the values last received (``None``: not available) and the sender they came
from; for the parameters the consumers read back in time it holds their history (``signals.History``:
sample-and-hold lookups and window means at the lagged instants the estimators work on), and for those
read as "the latest one there is" the latest available value. The parts keep only what they derive
(filters, detectors, fitted maps, trip counters); the event of a new sample (a wheel-speed sample for
TVR, an accelerometer sample for the grade filter, a fuel-rate sample) reaches them from the chain,
which calls each part's ``on_group`` after feeding the layer.

What the layer holds is what its consumers ask for (``wanted``, each consumer's ``WANTED_GROUPS``); the
decoder is built from the same mapping, so it unpacks nothing else.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Mapping

from fume_agent.decoder import Decoded
from fume_agent.signals import History, trusted_pitch_deg


class VehicleState:
    def __init__(self, wanted: Mapping[str, tuple[str, ...]]) -> None:
        self.wanted = dict(wanted)
        self.latest: dict[str, dict[str, float | None]] = {}  # group → its values as last received
        self.sources: dict[str, int] = {}  # group → the source address those values came from
        # Histories, in time order (out-of-order samples dropped and counted by History).
        self.torque_pct = History()  # EEC1 actual torque, percent of reference (with its fraction)
        self.engine_rpm = History()
        self.friction_pct = History()  # EEC3 nominal friction
        # Flags read sample-and-hold, as histories of changes; a state not reported counts as set.
        self.shifting = History()
        self.unlocked = History()  # torque converter not locked up
        self.turbine_rpm = History()  # ETC1 input shaft speed: the converter's turbine
        self.braking = History()  # EBC1's switch or pedal, or CCVS1's brake switch
        self.specific_force = History()  # VDC2 longitudinal acceleration, m/s²
        self.pitch_deg = History()  # SSI pitch, where the sensor says it may be trusted
        # The latest available values (None: none heard yet), whatever their timestamps' order.
        self.engine_speed_rpm: float | None = None
        self.engine_torque_pct: float | None = None
        self.friction_torque_pct: float | None = None
        self.reference_torque_nm: float | None = None  # EC1; a zero is no reference
        self.engine_inertia_kgm2: float | None = None
        self.current_gear: float | None = None

    def feed(self, group: Decoded) -> None:
        """Take one decoded (and source-selected) group in."""
        name = group.name
        self.latest[name] = group.values
        self.sources[name] = group.source
        update = _UPDATES.get(name)
        if update is not None:
            update(self, group.timestamp, group.values)

    def value(self, group: str, parameter: str) -> float | None:
        """A parameter's value as last received; None when not available or never heard."""
        return self.latest.get(group, _NOTHING).get(parameter)

    def source(self, group: str) -> int | None:
        """The source address the group's latest values came from (None: never heard)."""
        return self.sources.get(group)

    # --- per group: a parameter only some of the group's consumers ask for is read with get --------

    def _eec1(self, t: float, v: dict[str, float | None]) -> None:
        pct = v["ActualEnginePctTorque"]
        if pct is not None:
            pct += v["ActualEnginePctTorqueFrac"] or 0.0
            self.engine_torque_pct = pct
            self.torque_pct.append(t, pct)
        rpm = v["EngineSpeed"]
        if rpm is not None:
            self.engine_speed_rpm = rpm
            self.engine_rpm.append(t, rpm)

    def _eec3(self, t: float, v: dict[str, float | None]) -> None:
        friction = v["NominalFrictionPctTorque"]
        if friction is not None:
            self.friction_torque_pct = friction
            self.friction_pct.append(t, friction)

    def _ec1(self, t: float, v: dict[str, float | None]) -> None:
        reference = v["EngineReferenceTorque"]
        if reference:
            self.reference_torque_nm = reference
        inertia = v.get("EngineMomentOfInertia")
        if inertia is not None:
            self.engine_inertia_kgm2 = inertia

    def _etc1(self, t: float, v: dict[str, float | None]) -> None:
        shifting = v["TransShiftInProcess"]
        self.shifting.append_change(t, 1.0 if shifting is None else shifting)
        lockup = v["TorqueConverterLockupEngaged"]
        self.unlocked.append_change(t, 1.0 if lockup is None else 1.0 - lockup)
        turbine = v.get("TransInputShaftSpeed")
        if turbine is not None:
            self.turbine_rpm.append(t, turbine)

    def _etc2(self, t: float, v: dict[str, float | None]) -> None:
        gear = v["TransCurrentGear"]
        if gear is not None:
            self.current_gear = gear

    def _ebc1(self, t: float, v: dict[str, float | None]) -> None:
        pedal, switch = v.get("BrakePedalPosition"), v["EBSBrakeSwitch"]
        self.braking.append_change(t, 1.0 if (switch or 0) > 0 or (pedal or 0) > 1.0 else 0.0)

    def _ccvs1(self, t: float, v: dict[str, float | None]) -> None:
        if v["BrakeSwitch"]:
            self.braking.append_change(t, 1.0)

    def _vdc2(self, t: float, v: dict[str, float | None]) -> None:
        accel = v["LongitudinalAcceleration"]
        if accel is not None:
            self.specific_force.append(t, accel)

    def _ssi(self, t: float, v: dict[str, float | None]) -> None:
        pitch = trusted_pitch_deg(v)
        if pitch is not None:
            self.pitch_deg.append(t, pitch)


_NOTHING: dict[str, float | None] = {}  # the values of a group never heard
_UPDATES: dict[str, Callable[[VehicleState, float, dict[str, float | None]], None]] = {
    "EEC1": VehicleState._eec1,
    "EEC3": VehicleState._eec3,
    "EC1": VehicleState._ec1,
    "ETC1": VehicleState._etc1,
    "ETC2": VehicleState._etc2,
    "EBC1": VehicleState._ebc1,
    "CCVS1": VehicleState._ccvs1,
    "VDC2": VehicleState._vdc2,
    "SSI": VehicleState._ssi,
}


def mean_of(history: History, t0: float, t1: float, f: Callable[[float], float]) -> float | None:
    """Mean of ``f`` of the samples in [t0, t1], or None when there are none (History.mean of a
    derived signal, without keeping its history twice)."""
    i = bisect.bisect_left(history.times, t0)
    j = bisect.bisect_right(history.times, t1)
    if j <= i:
        return None
    return math.fsum(map(f, history.values[i:j])) / (j - i)


class ResumedEngineConstants:
    """For a part that resumes EC1's constants from a checkpoint: they stand until EC1 is heard."""

    state: VehicleState
    _resumed_reference_nm: float | None = None
    _resumed_inertia_kgm2: float = 0.0

    @property
    def reference_torque_nm(self) -> float | None:
        heard = self.state.reference_torque_nm
        return self._resumed_reference_nm if heard is None else heard

    @property
    def engine_inertia_kgm2(self) -> float:
        heard = self.state.engine_inertia_kgm2
        return self._resumed_inertia_kgm2 if heard is None else heard

    def resume_engine_constants(self, reference_torque_nm: float | None, inertia_kgm2: float) -> None:
        self._resumed_reference_nm = reference_torque_nm
        self._resumed_inertia_kgm2 = inertia_kgm2
