"""The 64-bit J1939-81 NAME: the identity an ECU claims an address with, compared as an integer."""

from __future__ import annotations

from dataclasses import dataclass

# (field, lowest bit, width), least significant first; bit 48 is reserved and sent as 0.
_LAYOUT = (
    ("identity_number", 0, 21),
    ("manufacturer_code", 21, 11),
    ("ecu_instance", 32, 3),
    ("function_instance", 35, 5),
    ("function", 40, 8),
    ("reserved", 48, 1),
    ("vehicle_system", 49, 7),
    ("vehicle_system_instance", 56, 4),
    ("industry_group", 60, 3),
    ("arbitrary_address_capable", 63, 1),
)


@dataclass(frozen=True)
class Name:
    identity_number: int
    manufacturer_code: int
    ecu_instance: int = 0
    function_instance: int = 0
    function: int = 0
    vehicle_system: int = 0
    vehicle_system_instance: int = 0
    industry_group: int = 0
    arbitrary_address_capable: bool = False
    # Kept so a peer's NAME with the bit set round-trips to the same value it arbitrates with.
    reserved: int = 0

    def __post_init__(self) -> None:
        for field_name, _, width in _LAYOUT:
            value = int(getattr(self, field_name))
            if not 0 <= value < 1 << width:
                raise ValueError(f"NAME {field_name}={value} does not fit {width} bits")

    @property
    def value(self) -> int:
        """The integer arbitration compares: the lower NAME wins an address."""
        total = 0
        for field_name, shift, _ in _LAYOUT:
            total |= int(getattr(self, field_name)) << shift
        return total

    def to_bytes(self) -> bytes:
        return self.value.to_bytes(8, "little")

    @classmethod
    def from_value(cls, value: int) -> Name:
        if not 0 <= value < 1 << 64:
            raise ValueError(f"NAME value {value:#x} does not fit 64 bits")
        parts = {f: (value >> shift) & ((1 << width) - 1) for f, shift, width in _LAYOUT}
        parts["arbitrary_address_capable"] = bool(parts["arbitrary_address_capable"])
        return cls(**parts)

    @classmethod
    def from_bytes(cls, data: bytes) -> Name:
        if len(data) != 8:
            raise ValueError(f"a NAME is 8 bytes, got {len(data)}")
        return cls.from_value(int.from_bytes(data, "little"))
