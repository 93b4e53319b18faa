"""The kernel's count of frames it dropped before a reader took them (udp_multicast: the socket's receive
buffer), against frames really sent and really read on a private group."""

import can

from fume_hil.bus import kernel_drops, open_bus
from tools.processes import private_multicast_bus

SENT = 20_000  # far more than a receive buffer holds


def test_frames_a_reader_was_too_slow_for_are_counted_by_the_kernel():
    spec = private_multicast_bus()
    reader, sender = open_bus(spec), open_bus(spec)
    try:
        before = kernel_drops(reader)
        for k in range(SENT):  # the reader takes none of them meanwhile
            sender.send(
                can.Message(arbitration_id=0x18FEF100, data=k.to_bytes(8, "little"), is_extended_id=True)
            )
        read = 0
        while reader.recv(timeout=0.2) is not None:
            read += 1
        dropped = kernel_drops(reader) - before
    finally:
        reader.shutdown()
        sender.shutdown()
    assert 0 < read < SENT
    assert dropped == SENT - read
