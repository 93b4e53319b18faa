"""A listener on a real udp_multicast bus survives datagrams that are no CAN frame."""

import socket

import can

from fume_hil.bus import Receiver, open_bus
from tools.processes import private_multicast_bus


def test_a_datagram_that_is_no_frame_is_counted_and_the_next_frame_still_arrives():
    spec = private_multicast_bus()
    _, group, port = spec.split(":")
    listener, sender = Receiver(open_bus(spec)), open_bus(spec)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            sock.sendto(b"\xc1 no packed frame", (group, int(port)))
        sender.send(can.Message(arbitration_id=0x18FEF100, data=bytes(8), is_extended_id=True))
        received = [listener.recv(1.0) for _ in range(2)]
    finally:
        listener.bus.shutdown()
        sender.shutdown()
    assert listener.unreadable == 1
    assert [m.arbitration_id for m in received if m is not None] == [0x18FEF100]
