import pytest

from fume_hil.j1939.dm1 import MAX_DTCS, Dtc, Lamps, decode_dm1, encode_dm1

AMBER = Lamps(amber_warning=1)


def test_worked_example_and_high_spn_bits():
    assert Dtc(110, 0, 3).to_bytes() == bytes.fromhex("6E000003")
    assert Dtc(0x7FFFE, 31, 0x7F).to_bytes() == bytes([0xFE, 0xFF, 0xFF, 0x7F])
    assert Dtc(0x50000 | 523, 4, 1).to_bytes() == bytes([0x0B, 0x02, 0b1010_0100, 0x01])


def test_zero_and_one_dtc_are_eight_bytes():
    assert encode_dm1(Lamps(), []) == bytes.fromhex("00FF00000000FFFF")
    assert encode_dm1(AMBER, [Dtc(110, 0, 3)]) == bytes.fromhex("04FF6E000003FFFF")
    assert decode_dm1(bytes.fromhex("00FF00000000FFFF")) == (Lamps(), [])
    assert decode_dm1(bytes.fromhex("04FF6E000003FFFF")) == (AMBER, [Dtc(110, 0, 3)])


@pytest.mark.parametrize("n", [2, 5])
def test_several_dtcs_round_trip_at_2_plus_4n_bytes(n):
    dtcs = [Dtc(100 + k, k, k + 1) for k in range(n)]
    lamps = Lamps(mil=1, red_stop=1, mil_flash=0b01)
    data = encode_dm1(lamps, dtcs)
    assert len(data) == 2 + 4 * n
    assert decode_dm1(data) == (lamps, dtcs)


def test_lamp_bits():
    lamps = Lamps(mil=1, red_stop=0, amber_warning=1, protect=1, mil_flash=0, protect_flash=1)
    assert lamps.to_bytes() == bytes([0b01_00_01_01, 0b00_11_11_01])
    assert Lamps.from_bytes(*lamps.to_bytes()) == lamps
    with pytest.raises(ValueError, match="2-bit"):
        Lamps(mil=4)


def test_short_non_conformant_frames_and_fillers():
    assert decode_dm1(bytes([0x04, 0xFF])) == (AMBER, [])  # can-j1939, no DTC
    assert decode_dm1(bytes.fromhex("04FF6E000003")) == (AMBER, [Dtc(110, 0, 3)])  # can-j1939, one DTC
    na_dtc = bytes([0xFF, 0xFF, 0xFF, 0xFF])
    assert decode_dm1(bytes([0, 0xFF]) + na_dtc + bytes(4) + bytes.fromhex("6E000003")) == (
        Lamps(),
        [Dtc(110, 0, 3)],
    )


def test_impossible_data_raises():
    with pytest.raises(ValueError, match="no lamp status"):
        decode_dm1(b"\x00")
    with pytest.raises(ValueError, match="truncated"):
        decode_dm1(bytes.fromhex("04FF6E0000"))
    with pytest.raises(ValueError, match="legacy"):
        decode_dm1(bytes.fromhex("04FF6E000083FFFF"))
    with pytest.raises(ValueError, match="SPN"):
        Dtc(0x80000, 0)
    with pytest.raises(ValueError, match="do not fit"):
        encode_dm1(Lamps(), [Dtc(1, 1)] * (MAX_DTCS + 1))
    assert len(encode_dm1(Lamps(), [Dtc(1, 1)] * MAX_DTCS)) <= 1785
