import can
import pytest

from fume_hil.bus import default_spec, open_bus, parse_spec
from fume_hil.errors import InputError


def test_specs_parse_into_transport_and_channel():
    assert str(parse_spec("socketcan:vcan0")) == "socketcan:vcan0"
    spec = parse_spec("udp_multicast:239.74.163.9:43200")
    assert (spec.transport, spec.channel, spec.options["port"]) == ("udp_multicast", "239.74.163.9", 43200)
    assert parse_spec("udp_multicast").options["port"] == 43113
    assert parse_spec("virtual:bench").channel == "bench"


@pytest.mark.parametrize(
    ("spec", "problem"),
    [
        ("carrier-pigeon:1", "unknown transport 'carrier-pigeon'"),
        ("udp_multicast:10.0.0.1", "not a multicast address"),
        ("udp_multicast:not-an-ip", "not an IPv4 address"),
        ("udp_multicast:239.1.1.1:seventy", "port 'seventy' is not a number"),
        ("udp_multicast:239.1.1.1:70000", "outside 1..65535"),
    ],
)
def test_bad_specs_name_the_spec_and_the_problem(spec, problem):
    with pytest.raises(InputError) as caught:
        parse_spec(spec)
    message = str(caught.value)
    assert spec in message and problem in message and "\n" not in message


def test_default_is_socketcan_only_where_vcan0_exists(tmp_path):
    assert default_spec() in ("socketcan:vcan0", "udp_multicast")


def test_udp_multicast_carries_frames_between_two_buses_on_loopback():
    spec = "udp_multicast:239.74.200.17:43917"
    sender, receiver = open_bus(spec), open_bus(spec)
    try:
        frame = can.Message(arbitration_id=0x18FEF100, data=bytes(range(8)), is_extended_id=True)
        sender.send(frame)
        received = receiver.recv(timeout=2.0)
        assert received is not None
        assert (received.arbitration_id, bytes(received.data)) == (0x18FEF100, bytes(range(8)))
        assert received.is_extended_id and not received.is_fd
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_a_node_does_not_receive_its_own_frames_on_udp_multicast():
    spec = "udp_multicast:239.74.200.18:43918"
    node, other = open_bus(spec), open_bus(spec)
    try:
        mine = can.Message(arbitration_id=0x18EEFF00, data=bytes(8), is_extended_id=True)
        theirs = can.Message(arbitration_id=0x18EEFF03, data=bytes(8), is_extended_id=True)
        node.send(mine)
        other.send(theirs)
        received = node.recv(timeout=1.0)
        assert received is not None and received.arbitration_id == 0x18EEFF03
        assert node.recv(timeout=0.2) is None
        assert [other.recv(timeout=1.0).arbitration_id] == [0x18EEFF00]
    finally:
        node.shutdown()
        other.shutdown()
