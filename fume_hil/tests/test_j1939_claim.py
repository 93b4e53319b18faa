import pytest

from fume_hil.j1939 import frame_id
from fume_hil.j1939.claim import AddressClaimer
from fume_hil.j1939.name import Name
from fume_hil.j1939.request import ack_frame, parse_request, request_frame

ENGINE = Name(identity_number=1234, manufacturer_code=0x123, function=0, industry_group=1)
RIVAL_LOWER = Name(identity_number=1, manufacturer_code=0x001, function=0, industry_group=1)
RIVAL_HIGHER = Name(identity_number=1, manufacturer_code=0x7FF, function=0, industry_group=1)


def claim(name: Name, source: int) -> tuple[int, bytes]:
    return frame_id(0xEE00, source, 6), name.to_bytes()


def test_name_layout_and_round_trip():
    name = Name(
        identity_number=0x1ABCDE,
        manufacturer_code=0x5A5,
        ecu_instance=5,
        function_instance=0x13,
        function=0x81,
        vehicle_system=0x55,
        vehicle_system_instance=0xA,
        industry_group=2,
        arbitrary_address_capable=True,
    )
    expected = (
        0x1ABCDE
        | 0x5A5 << 21
        | 5 << 32
        | 0x13 << 35
        | 0x81 << 40
        | 0x55 << 49
        | 0xA << 56
        | 2 << 60
        | 1 << 63
    )
    assert name.value == expected
    data = name.to_bytes()
    assert data == expected.to_bytes(8, "little")
    assert (
        data[4] == 0x13 << 3 | 5
        and data[5] == 0x81
        and data[6] == 0x55 << 1
        and data[7] == 0x80 | 2 << 4 | 0xA
    )
    assert Name.from_bytes(data) == name
    assert Name.from_value((1 << 48) | 7).value == (1 << 48) | 7  # the reserved bit survives
    with pytest.raises(ValueError, match="identity_number"):
        Name(identity_number=1 << 21, manufacturer_code=0)
    with pytest.raises(ValueError, match="8 bytes"):
        Name.from_bytes(bytes(7))


def test_claim_and_250_ms_rule():
    ca = AddressClaimer(ENGINE, 0x00)
    assert not ca.can_transmit(0.0)
    assert ca.start(0.0) == [(0x18EEFF00, ENGINE.to_bytes())]
    assert ca.can_transmit(0.0)  # 0..127 are usable at once
    tool = AddressClaimer(ENGINE, 0x80)
    tool.start(1.0)
    assert not tool.can_transmit(1.2) and tool.can_transmit(1.25)
    ca_f9 = AddressClaimer(ENGINE, 0xF9)
    ca_f9.start(0.0)
    assert ca_f9.can_transmit(0.0)  # 248..253 too


def test_lower_name_wins_and_we_defend():
    ca = AddressClaimer(ENGINE, 0x00)
    ca.start(0.0)
    assert ca.on_frame(*claim(RIVAL_HIGHER, 0x00), 0.1) == [(0x18EEFF00, ENGINE.to_bytes())]
    assert ca.address == 0x00 and ca.can_transmit(0.1)
    assert ca.on_frame(*claim(ENGINE, 0x00), 0.2) == []  # our own echo


def test_loser_without_arbitrary_capability_cannot_claim():
    ca = AddressClaimer(ENGINE, 0x00)
    ca.start(0.0)
    assert ca.on_frame(*claim(RIVAL_LOWER, 0x00), 0.1) == [(0x18EEFFFE, ENGINE.to_bytes())]
    assert ca.cannot_claim and ca.address is None and not ca.can_transmit(5.0)
    assert ca.table == {0x00: RIVAL_LOWER.value}
    # It still answers a global request for Address Claimed, from the null address.
    assert ca.on_frame(*request_frame(0xEE00, 0xF9), 0.2) == [(0x18EEFFFE, ENGINE.to_bytes())]
    assert ca.on_frame(*request_frame(0xEE00, 0xF9, destination=0x00), 0.2) == []


def test_arbitrary_capable_loser_moves_to_a_free_address():
    name = Name(identity_number=99, manufacturer_code=0x7FF, arbitrary_address_capable=True)
    ca = AddressClaimer(name, 0x80)
    ca.start(0.0)
    ca.on_frame(*claim(RIVAL_HIGHER, 0x81), 0.05)  # 0x81 is taken by someone else
    frames = ca.on_frame(*claim(RIVAL_LOWER, 0x80), 0.1)
    assert frames == [(0x18EEFF82, name.to_bytes())]
    assert ca.address == 0x82 and not ca.can_transmit(0.3) and ca.can_transmit(0.36)
    assert ca.table == {0x80: RIVAL_LOWER.value, 0x81: RIVAL_HIGHER.value}


def test_answers_requests_for_address_claimed():
    ca = AddressClaimer(ENGINE, 0x00)
    assert ca.on_frame(*request_frame(0xEE00, 0xF9), 0.0) == []  # not started yet
    ca.start(0.0)
    assert request_frame(0xEE00, 0xF9) == (0x18EAFFF9, bytes([0x00, 0xEE, 0x00]))
    for destination in (0xFF, 0x00):
        assert ca.on_frame(*request_frame(0xEE00, 0xF9, destination), 0.1) == [
            (0x18EEFF00, ENGINE.to_bytes())
        ]
    assert ca.on_frame(*request_frame(0xEE00, 0xF9, 0x03), 0.1) == []  # asked someone else
    assert ca.on_frame(*request_frame(0xFEE3, 0xF9, 0x00), 0.1) == []  # another PGN


def test_request_and_ack_bytes():
    assert request_frame(65251, 0xF9, 0x00) == (0x18EA00F9, bytes.fromhex("E3FE00"))
    assert parse_request(0x18EA00F9, bytes.fromhex("E3FE00")) == (0xF9, 0x00, 65251)
    assert parse_request(0x18EAFFF9, bytes.fromhex("E3FE00FFFFFFFFFF")) == (0xF9, 0xFF, 65251)
    assert parse_request(0x18EA00F9, bytes(2)) is None
    assert parse_request(0x18FEE300, bytes(8)) is None
    nack = ack_frame(1, 65251, 0x00, 0xF9)
    assert nack == (0x18E8FF00, bytes([0x01, 0xFF, 0xFF, 0xFF, 0xF9, 0xE3, 0xFE, 0x00]))
    assert ack_frame(0, 0xEE00, 0x00, 0xF9)[1][0] == 0
    with pytest.raises(ValueError, match="control"):
        ack_frame(4, 0, 0, 0)
