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
