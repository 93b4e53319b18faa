"""Which truck this is: what the bus says about the vehicle, checked against an installation.

At the start of a run the agent listens for a bounded time (WINDOW_S of frame time, and of wall time on
a live bus) to what identifies the truck:

- the address claims: each address's NAME, whose function field names the engine (0; where no claim
  was heard, the engine's preferred address 0x00);
- component identification (CI, PGN 65259, ``make*model*serial*unit*``), which an ECU sends when asked:
  a cluster, a cab controller or a telematics unit requests it, by single frame or BAM;
- vehicle identification (VI, PGN 65260, ``VIN*``);
- the engine's EC1 (PGN 65251): its reference torque (SPN 544), present in every revision's length.

An installation names its engine (make and model as CI gives them, reference torque with its range; see
``installations.py``) and, for one unit, its VIN. Each of those the bus carried agrees or disagrees:
any disagreement is a mismatch, an agreement without one a match, and nothing heard leaves it
unconfirmed. ``choose`` picks the one shipped installation the bus matches, or says which it could
not tell apart. Listening stops as soon as everything the checks need was heard, or a disagreement.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Literal

import can

from bus_profiles import load_database
from fume_agent.installations import Installation, load_installation, shipped
from fume_hil.errors import InputError
from fume_hil.j1939.ids import NULL_ADDRESS, PGN_ADDRESS_CLAIMED, PGN_TP_CM, PGN_TP_DT, split_id
from fume_hil.j1939.raw import valid_max
from fume_hil.j1939.transport import BamReceiver

PGN_CI = 65259  # component identification
PGN_VI = 65260  # vehicle identification
PGN_EC1 = 65251
ENGINE_FUNCTION = 0  # NAME function of an engine (J1939-81)
ENGINE_PREFERRED_ADDRESS = 0x00
# EC1 comes every 5 s, and a cluster or cab asks for CI every few seconds: 30 s hears each several times
# (and the identity of a truck whose ECUs answer no Request at all, from EC1 alone).
WINDOW_S = 30.0

Status = Literal["match", "mismatch", "unconfirmed"]
STATUS_VALUE = {"match": 1.0, "unconfirmed": 0.0, "mismatch": -1.0}  # the health sample's value


def _ec1_reference_torque() -> tuple[int, int, float, float]:
    """SPN 544's place in EC1 as the project's DBC has it: (first byte, bytes, scale, offset)."""
    signal = load_database().get_message_by_name("EC1").get_signal_by_name("EngineReferenceTorque")
    return signal.start // 8, signal.length // 8, float(signal.scale), float(signal.offset)


_REF_BYTE, _REF_BYTES, _REF_SCALE, _REF_OFFSET = _ec1_reference_torque()


def _text(data: bytes) -> str:
    """ASCII of a CI or VI field list: padding (0xFF, NUL) dropped."""
    return data.replace(b"\xff", b"").replace(b"\x00", b"").decode("ascii", errors="replace")


@dataclass(frozen=True)
class Component:
    make: str
    model: str
    serial: str
    unit: str

    @classmethod
    def parse(cls, data: bytes) -> Component:
        fields = [part.strip() for part in _text(data).split("*")]
        make, model, serial, unit = [*fields, "", "", "", ""][:4]
        return cls(make, model, serial, unit)

    def describe(self) -> str:
        return " ".join(part for part in (self.make, self.model) if part) or "(no make or model)"


def _normal(text: str) -> str:
    """Make and model compared as an installer writes them: case, spaces and dashes aside."""
    return "".join(ch for ch in text.upper() if ch.isalnum())


@dataclass
class BusIdentity:
    """What the bus said about the truck, by sender."""

    names: dict[int, int] = field(default_factory=dict)  # address -> NAME from its claim
    components: dict[int, Component] = field(default_factory=dict)
    vins: dict[int, str] = field(default_factory=dict)
    reference_torque_nm: dict[int, float] = field(default_factory=dict)  # from each sender's EC1
    first_t: float | None = None
    last_t: float | None = None

    @property
    def engine_address(self) -> int:
        engines = [sa for sa, name in self.names.items() if (name >> 40) & 0xFF == ENGINE_FUNCTION]
        return min(engines, default=ENGINE_PREFERRED_ADDRESS)

    @property
    def engine(self) -> Component | None:
        return self.components.get(self.engine_address)

    @property
    def engine_reference_torque_nm(self) -> float | None:
        return self.reference_torque_nm.get(self.engine_address)

    @property
    def vin(self) -> str | None:
        return self.vins.get(self.engine_address) or next(iter(self.vins.values()), None)

    @property
    def heard_s(self) -> float:
        return 0.0 if self.first_t is None or self.last_t is None else self.last_t - self.first_t

    def describe(self) -> str:
        parts = []
        if self.engine is not None:
            parts.append(f"engine {self.engine.describe()}")
        if self.engine_reference_torque_nm is not None:
            parts.append(f"reference torque {self.engine_reference_torque_nm:.0f} N·m")
        if self.vin:
            parts.append(f"VIN {self.vin}")
        return ", ".join(parts) or "nothing that identifies the truck"


@dataclass(frozen=True)
class Check:
    installation: Installation
    status: Status
    reasons: tuple[str, ...]  # the disagreements of a mismatch, else what agreed (or why unconfirmed)

    def describe(self) -> str:
        return f"{self.installation.vehicle} ({self.installation.source}): {self.status}: " + "; ".join(
            self.reasons
        )


def check(identity: BusIdentity, installation: Installation) -> Check:
    """How what the bus said fits an installation's engine and VIN."""
    engine = installation.engine
    agree: list[str] = []
    disagree: list[str] = []
    torque = identity.engine_reference_torque_nm
    if engine is not None and torque is not None:
        low, high = engine.reference_torque_nm.band()
        said = f"reference torque {torque:.0f} N·m"
        (agree if low <= torque <= high else disagree).append(
            f"{said}, the installation's {low:.0f}..{high:.0f}"
        )
    component = identity.engine
    if engine is not None and component is not None:
        if engine.make is not None:
            same = _normal(component.make) == _normal(engine.make)
            (agree if same else disagree).append(
                f"engine make {component.make!r}, the installation's {engine.make!r}"
            )
        if engine.model is not None:
            same = _normal(engine.model) in _normal(component.model)
            target = agree if same else disagree
            target.append(f"engine model {component.model!r}, the installation's {engine.model!r}")
    if installation.vin is not None and identity.vin is not None:
        same = identity.vin.strip().upper() == installation.vin.upper()
        (agree if same else disagree).append(f"VIN {identity.vin}, the installation's {installation.vin}")
    if disagree:
        return Check(installation, "mismatch", tuple(disagree))
    if agree:
        return Check(installation, "match", tuple(agree))
    why = (
        "the installation names no engine"
        if engine is None and installation.vin is None
        else (f"heard no component identification or EC1 from the engine in {identity.heard_s:.0f} s")
    )
    return Check(installation, "unconfirmed", (why,))


def choose(identity: BusIdentity, candidates: Iterable[Installation] | None = None) -> Installation:
    """The one candidate (default: every shipped installation) the bus matches; an InputError that says
    what was heard and which it could not tell apart, or that nothing identified the truck."""
    installations = list(candidates) if candidates is not None else [load_installation(v) for v in shipped()]
    checks = [check(identity, installation) for installation in installations]
    matches = [c.installation for c in checks if c.status == "match"]
    if len(matches) == 1:
        return matches[0]
    heard = identity.describe()
    if len(matches) > 1:
        names = ", ".join(i.vehicle for i in matches)
        raise InputError(
            "--vehicle", f"the bus ({heard}) fits {names}: cannot tell them apart; give --vehicle"
        )
    if all(c.status == "unconfirmed" for c in checks):
        raise InputError(
            "--vehicle",
            f"heard nothing that identifies the truck in {identity.heard_s:.0f} s of bus (no component "
            "identification, no EC1 reference torque): give --vehicle or --installation",
        )
    raise InputError("--vehicle", f"the bus ({heard}) matches no shipped installation: give --installation")


class IdentityListener:
    """Fed every frame at the start of a run; ``identity`` is what was heard so far."""

    def __init__(self) -> None:
        self.identity = BusIdentity()
        self._bam = BamReceiver()

    def feed(self, frame: can.Message) -> None:
        if not frame.is_extended_id or frame.is_error_frame or frame.is_remote_frame:
            return
        heard = self.identity
        if heard.first_t is None:
            heard.first_t = frame.timestamp
        heard.last_t = frame.timestamp
        fid = split_id(frame.arbitration_id)
        data = bytes(frame.data)
        if fid.pgn == PGN_ADDRESS_CLAIMED:
            if len(data) == 8 and fid.source < NULL_ADDRESS:
                heard.names[fid.source] = int.from_bytes(data, "little")
        elif fid.pgn == PGN_TP_CM:
            self._bam.on_cm(fid.source, fid.destination, data, frame.timestamp)
        elif fid.pgn == PGN_TP_DT:
            done = self._bam.on_dt(fid.source, data, frame.timestamp)
            if done is not None:
                self._message(done.pgn, done.source, done.data)
        elif fid.pgn in (PGN_CI, PGN_VI):
            self._message(fid.pgn, fid.source, data)

    def _message(self, pgn: int, source: int, data: bytes) -> None:
        heard = self.identity
        if pgn == PGN_CI:
            heard.components[source] = Component.parse(data)
        elif pgn == PGN_VI:
            vin = _text(data).split("*")[0].strip()
            if vin:
                heard.vins[source] = vin
        elif pgn == PGN_EC1 and len(data) >= _REF_BYTE + _REF_BYTES:
            raw = int.from_bytes(data[_REF_BYTE : _REF_BYTE + _REF_BYTES], "little")
            if raw <= valid_max(8 * _REF_BYTES):
                heard.reference_torque_nm[source] = raw * _REF_SCALE + _REF_OFFSET

    def settled(self, installations: Iterable[Installation]) -> bool:
        """Whether more listening can change the checks of these installations: all they can check was
        heard, or one of them already disagrees."""
        heard = self.identity
        for installation in installations:
            engine = installation.engine
            needs_ci = engine is not None and engine.make is not None
            if (
                (engine is not None and heard.engine_reference_torque_nm is None)
                or (needs_ci and heard.engine is None)
                or (installation.vin is not None and heard.vin is None)
            ) and check(heard, installation).status != "mismatch":
                return False
        return True

    def listen(
        self, frames: Iterable[can.Message | None], installations: list[Installation], live: bool = False
    ) -> Iterator[can.Message | None]:
        """Read ``frames`` until the checks of ``installations`` are settled or the window is over (frame
        time; on a live bus wall time as well); returns every frame, the ones read first included."""
        stream = iter(frames)
        read: list[can.Message | None] = []
        started = time.monotonic()
        if any(i.engine is not None or i.vin is not None for i in installations):
            for frame in stream:
                read.append(frame)
                if frame is not None:
                    self.feed(frame)
                heard = self.identity
                over = heard.heard_s >= WINDOW_S or (live and time.monotonic() - started >= WINDOW_S)
                if over or ((frame is None or len(read) % 64 == 0) and self.settled(installations)):
                    break
        return itertools.chain(read, stream)
