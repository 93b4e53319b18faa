"""J1939 raw-value conventions: what a parameter's top codes mean (J1939-71 ranges).

A decoder tests the raw value against these before scaling: cantools does not.
"""

from __future__ import annotations


def valid_max(length_bits: int) -> int:
    """Largest raw value that carries data for a parameter of this width.

    1, 2 and 4 bytes end at 0xFA, 0xFAFF, 0xFAFFFFFF; 2-bit states use 00/01 (10 error, 11 n/a);
    other widths of 3..7 bits reserve their top two codes (error, not available).
    """
    if length_bits >= 8 and length_bits % 8 == 0:
        return (0xFB << (length_bits - 8)) - 1
    if length_bits <= 2:
        return 1
    return (1 << length_bits) - 3


def not_available(length_bits: int) -> int:
    """The all-ones code a sender uses for a parameter it does not have."""
    return (1 << length_bits) - 1


def raw_is_valid(raw: int, length_bits: int) -> bool:
    return 0 <= raw <= valid_max(length_bits)
