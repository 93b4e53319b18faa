import os

from fume_hil.can_bits import _stuff_bits, extended_frame_bits


def test_bit_length_of_a_real_eec1_frame_matches_the_worked_figure():
    # 0CF00400#F07D859B0FFFFF85: 131 bits before stuffing, 9 stuff bits (j1939-facts §3).
    assert extended_frame_bits(0x0CF00400, bytes.fromhex("F07D859B0FFFFF85")) == 140


def test_bit_lengths_stay_between_unstuffed_and_worst_case():
    for _ in range(500):
        dlc = os.urandom(1)[0] % 9
        bits = extended_frame_bits(int.from_bytes(os.urandom(4), "big") & 0x1FFFFFFF, os.urandom(dlc))
        assert 67 + 8 * dlc <= bits <= 67 + 8 * dlc + (54 + 8 * dlc - 1) // 4


def test_stuffing_counts_runs_including_the_stuffed_bit():
    assert _stuff_bits("0000") == 0
    assert _stuff_bits("00000") == 1
    assert _stuff_bits("0" * 9) == 1  # after the stuffed 1, four more zeros are not yet a run of five
    assert _stuff_bits("0" * 10) == 2
    assert _stuff_bits("0000011110") == 2  # the stuffed 1 joins the four 1s that follow


def _reference_crc15(bits: str) -> int:
    crc = 0
    for bit in bits:
        feedback = (crc >> 14) ^ (bit == "1")
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= 0x4599
    return crc


def _reference_stuff_bits(bits: str) -> int:
    inserted, level, run = 0, "", 0
    for bit in bits:
        run = run + 1 if bit == level else 1
        level = bit
        if run == 5:
            inserted += 1
            level, run = ("1" if bit == "0" else "0"), 1
    return inserted


def test_fast_crc_and_stuffing_agree_with_the_bit_by_bit_definitions():
    import random

    from fume_hil.can_bits import _crc15

    for _ in range(2000):
        bits = "".join(random.choice("0001111") for _ in range(random.randint(1, 160)))
        assert _crc15(bits) == _reference_crc15(bits)
        assert _stuff_bits(bits) == _reference_stuff_bits(bits)


def test_the_byte_table_count_agrees_with_the_bit_string_definition():
    import random

    from fume_hil.can_bits import reference_frame_bits

    for _ in range(5000):
        arbitration_id = random.getrandbits(29)
        data = bytes(random.choice((0x00, 0xFF, random.getrandbits(8))) for _ in range(random.randint(0, 8)))
        assert extended_frame_bits.__wrapped__(arbitration_id, data) == reference_frame_bits(
            arbitration_id, data
        )
