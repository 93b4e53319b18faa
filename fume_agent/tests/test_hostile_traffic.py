"""Broken and hostile bus traffic against the agent's decoder, its choice of sender and its security
monitor: every broken kind is counted by name and nothing raises, transport memory stays bounded,
several senders of one group are normal traffic (the consumers hear the one each parameter is chosen
from), and each attack is reported with its time, address and NAME(s)."""

import tracemalloc

import can
import pytest

from bus_profiles import load_database
from fume_agent.address_book import AddressBook
from fume_agent.decoder import J1939Decoder
from fume_agent.pipeline import WANTED_GROUPS, Pipeline
from fume_agent.security import LEARN_S, REQUEST_BURST, WINDOW_S, SecurityMonitor
from fume_agent.source_selection import SourceSelection
from fume_hil.j1939 import frame_id
from fume_hil.j1939.ids import PGN_ADDRESS_CLAIMED, PGN_REQUEST
from fume_hil.j1939.name import Name
from fume_hil.j1939.transport import CM_ABORT, CM_RTS, MAX_BAM_SESSIONS, MAX_SIZE, T1_S, bam_frames

CCVS1_50_KMH = bytes([0xFF, 0x00, 0x32, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
CCVS1_NO_SPEED = bytes([0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])  # the cab's: speed not available
EEC1_1200 = bytes([0xFF, 0x7D, 0xA0, 0x80, 0x25, 0xFF, 0xFF, 0xFF])  # 35 %, 1200 rpm
ENGINE = Name(identity_number=0x2A000, manufacturer_code=0x2A0, function=0).value
TRANSMISSION = Name(identity_number=0x2A003, manufacturer_code=0x2A0, function=3).value
BRAKES = Name(identity_number=0x2A00B, manufacturer_code=0x2A0, function=9).value
CAB = Name(identity_number=0x2A031, manufacturer_code=0x2A0, function=61).value
BENCH = Name(identity_number=0x1F027, manufacturer_code=0x2A0, function=62).value


def _frame(arbitration_id, data, t=0.0, **kwargs):
    kwargs.setdefault("is_extended_id", True)
    return can.Message(arbitration_id=arbitration_id, data=data, timestamp=t, **kwargs)


def _tp(pgn, source, data, t):
    return _frame(frame_id(pgn, source, 7), data, t)


def _claim(source, name, t):
    return _frame(frame_id(PGN_ADDRESS_CLAIMED, source, 6), name.to_bytes(8, "little"), t)


class _Bus:
    """Decoder, sender choice and security monitor wired as the agent wires them."""

    def __init__(self):
        self.decoder = J1939Decoder()
        book = AddressBook()
        self.selection = SourceSelection(book)
        self.reports = []
        self.security = SecurityMonitor(self.reports.append, book, {0xF004: "EEC1", 0xFEF1: "CCVS1"})
        self.decoder.on_claim = self.security.on_claim

    def feed(self, frame):
        self.security.on_frame(frame)
        group = self.decoder.feed(frame)
        return None if group is None else self.selection.select(group)

    def kinds(self):
        return [r.kind for r in self.reports]


def test_every_group_at_another_length_is_decoded_as_far_as_it_goes():
    decoder = J1939Decoder()
    for message in load_database().messages:
        payload = bytes(range(1, message.length + 2))  # no byte is 0xFF: every value inside is available
        for length in (0, 1, message.length - 1, message.length + 1):
            decoded = decoder.feed(_frame(message.frame_id, payload[:length]))
            for signal in message.signals:
                inside = signal.start + signal.length <= 8 * length
                assert (decoded.values[signal.name] is not None) == inside or signal.length < 8, signal.name
    assert decoder.malformed() == 0 and decoder.unaccounted() == 0


def test_frames_that_are_not_j1939_are_counted_by_why():
    decoder = J1939Decoder()
    frames = [
        _frame(0x7FF, bytes(8), is_extended_id=False),  # 11-bit
        _frame(0x18FEF100, bytes(8), is_remote_frame=True),  # remote frames carry no data
        _frame(0x18FEF100 | 1 << 25, CCVS1_50_KMH),  # extended data page: reserved in J1939
        _frame(0x0, b"", is_error_frame=True),
        _frame(0x1FFFFFFF, bytes(8)),  # every identifier bit set
    ]
    assert [decoder.feed(frame) for frame in frames] == [None] * 5
    report = decoder.report()
    assert report["not_j1939"] == 2 and report["error_frames"] == 1
    assert report["reserved_edp_bit"] == 2  # 0x1FFFFFFF has the EDP bit too
    assert decoder.malformed() == 5


def test_not_available_and_error_values_everywhere_decode_to_nothing_and_teach_nothing():
    decoder = J1939Decoder(wanted=WANTED_GROUPS)
    estimates = []
    pipeline = Pipeline(estimates.append)
    wanted = [message for message in load_database().messages if message.name in WANTED_GROUPS]
    for fill in (0xFF, 0xFE):  # not available, error indicator
        for k in range(600):  # 60 s of every group the pipeline reads, at 10 Hz
            for message in wanted:
                group = decoder.feed(_frame(message.frame_id, bytes([fill]) * message.length, t=k * 0.1))
                assert group is not None and all(value is None for value in group.values.values())
                pipeline.on_group(group)
    pipeline.finish()
    assert pipeline.accepted == 0 and not [e for e in estimates if e.name == "mass_kg"]


def test_duplicates_and_timestamps_going_backwards_are_dropped_by_the_histories():
    decoder = J1939Decoder(wanted=WANTED_GROUPS)
    pipeline = Pipeline(lambda estimate: None)
    eec1 = bytes([0xFF, 0x7D, 0xA0, 0x80, 0x25, 0xFF, 0xFF, 0xFF])  # 35 %, 1200 rpm
    for t in (1.0, 1.0, 2.0, 0.5, 3.0, -1e9, 1e12, 4.0):
        pipeline.on_group(decoder.feed(_frame(0x0CF00400, eec1, t)))
    assert pipeline.state.torque_pct.times == [1.0, 1.0, 2.0, 3.0, 1e12]
    assert pipeline.state.torque_pct.out_of_order == 3
    for t in (float("nan"), float("inf")):
        assert decoder.feed(_frame(0x0CF00400, eec1, t)) is None
    assert decoder.report()["timestamp_not_finite"] == 2


def test_a_burst_at_full_bus_load_is_decoded_frame_for_frame():
    # 250 kbit/s carries at most ~1,900 extended 8-byte frames a second; ten seconds of that, every
    # frame a valid group, all within the same few timestamps.
    decoder = J1939Decoder()
    frames = 19_000
    for k in range(frames):
        decoder.feed(_frame(0x18FEF100, CCVS1_50_KMH, t=k // 1900))
    assert decoder.counters["decoded"] == frames and decoder.malformed() == 0


# --- transport protocol abuse ----------------------------------------------------------------


def test_bam_abuse_is_counted_and_leaves_no_session_behind():
    decoder = J1939Decoder()
    ec1 = bam_frames(0xFEE3, bytes(40), 0x00)
    cm, dts = ec1[0].data, [f.data for f in ec1[1:]]
    decoder.feed(_tp(0xEC00, 0x00, cm, 0.0))  # an announcement, then no data at all
    decoder.feed(_tp(0xEC00, 0x17, cm, 5.0))  # the next transport frame clears the abandoned one
    assert decoder.bam.counters["tp_bam_timeout"] == 1
    for seq in (0, 1, 3):  # a gap: 1, 2, then 4
        decoder.feed(_tp(0xEB00, 0x17, dts[seq], 5.05 + seq * 0.05))
    decoder.feed(_tp(0xEC00, 0x17, cm, 6.0))
    for seq in (0, 0):  # a repeat
        decoder.feed(_tp(0xEB00, 0x17, dts[seq], 6.05))
    oversize = bytes([0x20, 0xFF, 0xFF, 0xFF, 0xFF, 0xE3, 0xFE, 0x00])  # 65,535 bytes in 255 packets
    decoder.feed(_tp(0xEC00, 0x17, oversize, 7.0))
    decoder.feed(_tp(0xEC00, 0x17, cm, 8.0))
    decoder.feed(_tp(0xEB00, 0x17, dts[0], 8.05))
    decoder.feed(_tp(0xEC00, 0x17, bytes([CM_ABORT, 3, 0xFF, 0xFF, 0xFF, 0xE3, 0xFE, 0x00]), 8.1))
    decoder.feed(_tp(0xEB00, 0x17, dts[1], 8.15))  # data after the sender's own abort
    decoder.feed(_tp(0xEC00, 0x00, cm[:5], 9.0))  # a short announcement
    counts = decoder.bam.counters
    assert counts["tp_dt_bad_sequence"] == 2
    assert counts["tp_bam_bad_announce"] == 1
    assert counts["tp_bam_aborted"] == 1 and counts["tp_dt_without_session"] == 1
    assert counts["tp_cm_bad_length"] == 1
    assert decoder.bam.open_sessions == 0 and "tp_bam_complete" not in counts


def test_connection_mode_floods_open_nothing_in_a_listen_only_agent():
    decoder = J1939Decoder()
    for source in range(250):
        rts = bytes([CM_RTS, 0xF9, 0x06, 0xFF, 0xFF, 0xE3, 0xFE, 0x00])  # 1785 bytes to address 0x00
        decoder.feed(_frame(frame_id(0xEC00, source, 7, destination=0x00), rts, source * 1e-3))
    assert decoder.bam.counters["tp_cm_not_bam"] == 250 and decoder.bam.open_sessions == 0


def test_concurrent_bam_sessions_are_capped_and_their_memory_bounded():
    decoder = J1939Decoder()
    announce = bam_frames(0xFF10, bytes(MAX_SIZE), 0x00)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for source in range(256):  # every address at once, the null and global ones included
        decoder.feed(_tp(0xEC00, source, announce[0].data, 0.0))
    for frame in announce[1:-1]:  # all but the last packet: every session as large as it gets
        for source in range(256):
            decoder.feed(_tp(0xEB00, source, frame.data, frame.delay_s * 1e-3))
    held = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert decoder.bam.open_sessions == MAX_BAM_SESSIONS == 254
    assert decoder.bam.counters["tp_cm_bad_source"] == 2
    assert held < 1_000_000, f"{held} bytes held by {MAX_BAM_SESSIONS} open sessions"
    decoder.feed(_tp(0xEC00, 0x00, bytes([0x20, 9, 0, 2, 0xFF, 0, 0xFF, 0]), 0.1 + T1_S + 0.01))
    assert decoder.bam.open_sessions == 1  # the fresh announcement; the 254 stale ones expired
    assert decoder.bam.counters["tp_bam_timeout"] == 254


# --- several senders: normal traffic -------------------------------------------------------


def test_the_cabs_ccvs1_without_wheel_speed_never_shadows_the_engines():
    bus = _Bus()
    heard = []
    for k in range(50):  # the tractor: the cab heard first, both at 10 Hz
        t = k * 0.1
        for source, data in ((0x31, CCVS1_NO_SPEED), (0x00, CCVS1_50_KMH)):
            group = bus.feed(_frame(0x18FEF100 | source, data, t + source * 1e-4))
            if group is not None:
                heard.append((group.source, group.values["WheelBasedVehicleSpeed"]))
    assert heard[0] == (0x31, None)  # before the engine was heard: the only sender, as it is
    assert heard[1:] == [(0x00, 50.0)] * 50 and bus.reports == []
    assert bus.selection.chosen()["CCVS1"]["WheelBasedVehicleSpeed"] == 0x00


def test_the_sender_is_chosen_by_its_function_and_kept_until_it_is_lost():
    bus = _Bus()
    for source, name in ((0x00, ENGINE), (0x0B, BRAKES), (0x31, CAB)):
        bus.feed(_claim(source, name, 0.0))
    ebc1 = {  # EBSBrakeSwitch (bits 6-7) from the cab and the brakes, the pedal only from the brakes
        0x00: bytes([0xFF] * 8),
        0x31: bytes([0x3F, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]),
        0x0B: bytes([0x3F, 0x10, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]),
    }
    delivered = []
    for k in range(30):
        for source in (0x31, 0x00, 0x0B) if k < 20 else (0x31, 0x00):  # the brakes fall silent at 2 s
            group = bus.feed(_frame(0x18F00100 | source, ebc1[source], k * 0.1 + source * 1e-4))
            if group is not None:
                delivered.append((k, group.source, group.values["BrakePedalPosition"]))
    assert [d for d in delivered if d[0] < 20] == [(0, 0x31, None)] + [(k, 0x0B, 6.4) for k in range(20)]
    # Lost: the cab, the function's second best, takes over what it has; the pedal stays unavailable.
    after = [d for d in delivered if d[0] >= 20]
    assert after and {source for _, source, _ in after} == {0x31} and after[-1][2] is None
    chosen = bus.selection.chosen()["EBC1"]
    assert (chosen["BrakePedalPosition"], chosen["EBSBrakeSwitch"]) == (None, 0x31)
    assert bus.reports == []


def test_two_senders_with_different_parameters_of_one_group_are_merged_never_masked():
    """ETC1's shift flag from one sender, the lock-up flag from another: the consumers hear ETC1 at the
    lead's cadence with both values; a None there would count against the sample."""
    bus = _Bus()
    bus.feed(_claim(0x03, TRANSMISSION, 0.0))
    # ETC1 byte 1: shift in process bits 4-5, lock-up bits 2-3 (0 = no, 3 = not available).
    lead, other = bytes([0xCF] + [0xFF] * 7), bytes([0xF3] + [0xFF] * 7)  # shift 0 / lock-up 0
    groups = []
    for k in range(20):
        for source, data in ((0x03, lead), (0x05, other)):
            group = bus.feed(_frame(0x0CF00200 | source, data, k * 0.01 + source * 1e-4))
            if group is not None:
                groups.append(group)
    assert {g.source for g in groups[1:]} == {0x03} and len(groups) == 20
    assert all(
        g.values["TransShiftInProcess"] == 0 and g.values["TorqueConverterLockupEngaged"] == 0
        for g in groups[1:]
    )


# --- attacks -----------------------------------------------------------------------------------


def _engine_traffic(bus, start, end, period=0.02):
    """EEC1 from the engine at its schedule; returns the groups the consumers heard."""
    out = []
    for k in range(round((end - start) / period)):
        group = bus.feed(_frame(0x0CF00400, EEC1_1200, start + k * period))
        if group is not None:
            out.append(group)
    return out


@pytest.mark.parametrize("rival", [ENGINE + 1, ENGINE - 1])
def test_a_second_name_at_the_engines_address_is_reported_and_its_frames_still_decoded(rival):
    bus = _Bus()
    bus.feed(_claim(0x00, ENGINE, 0.0))
    _engine_traffic(bus, 0.0, 10.0)
    bus.feed(_claim(0x00, rival, 10.0))
    bus.feed(_claim(0x00, ENGINE, 10.001))  # the engine defends (or, losing, would have to yield)
    assert len(_engine_traffic(bus, 10.01, 40.0)) == 1500  # decoded on, judged by content
    (report,) = bus.reports
    holder = min(ENGINE, rival)
    assert report.kind == "address_contested" and report.address == 0x00 and report.t == 10.0
    assert report.names == (holder, max(ENGINE, rival)) and report.detail["claimant"] == f"0x{rival:016x}"


def test_a_takeover_names_who_took_the_address_and_what_was_lost():
    bus = _Bus()
    bus.feed(_claim(0x00, ENGINE, 0.0))
    _engine_traffic(bus, 0.0, 10.0)
    bus.feed(_frame(0x18FEF100, CCVS1_50_KMH, 10.0))
    bus.feed(_claim(0x00, 0, 12.0))  # NAME 00..00: the highest priority there is
    bus.feed(_claim(0xFE, ENGINE, 12.001))  # the engine's Cannot Claim; it falls silent
    assert bus.kinds() == ["address_contested", "address_takeover"]
    takeover = bus.reports[1]
    assert takeover.address == 0x00 and takeover.names == (0, ENGINE) and takeover.t == 12.001
    assert takeover.detail["taken_by"] == f"0x{0:016x}" and takeover.detail["gave_up"] == f"0x{ENGINE:016x}"
    assert takeover.detail["lost_groups"] == ["CCVS1", "EEC1"]


def test_a_contender_that_loses_and_gives_up_is_no_takeover():
    bus = _Bus()
    bus.feed(_claim(0x00, ENGINE, 0.0))
    bus.feed(_claim(0x00, ENGINE + 5, 1.0))
    bus.feed(_claim(0x00, ENGINE, 1.001))
    bus.feed(_claim(0xFE, ENGINE + 5, 1.002))
    assert bus.kinds() == ["address_contested"]


def test_a_stream_interleaved_with_the_engines_is_reported_once_per_episode():
    bus = _Bus()
    bus.feed(_claim(0x00, ENGINE, 0.0))
    _engine_traffic(bus, 0.0, LEARN_S + 10.0)
    assert bus.reports == []
    start = LEARN_S + 10.0
    for k in range(500):  # 10 s of a second EEC1 stream, 7 ms after each of the engine's frames
        t = start + k * 0.02
        bus.feed(_frame(0x0CF00400, EEC1_1200, t))
        bus.feed(_frame(0x18F00400, EEC1_1200, t + 0.007))  # another priority: the same stream
    _engine_traffic(bus, start + 10.0, start + 30.0)
    (report,) = bus.reports
    assert report.kind == "interleaved_stream" and report.address == 0x00 and report.names == (ENGINE,)
    assert report.detail["group"] == "EEC1" and report.detail["schedule_ms"] == pytest.approx(20.0, abs=0.5)
    assert start < report.t <= start + 10.0 + WINDOW_S


@pytest.mark.parametrize(
    ("source", "name", "foreign"),
    [(0x03, TRANSMISSION, False), (0x0B, None, False), (0x27, BENCH, True), (0x2A, None, True)],
)
def test_tsc1_to_the_engine_from_an_address_with_no_business_commanding_it(source, name, foreign):
    bus = _Bus()
    bus.feed(_claim(0x00, ENGINE, 0.0))
    if name is not None:
        bus.feed(_claim(source, name, 0.0))
    for k in range(100):
        bus.feed(_frame(frame_id(0x0000, source, 3, destination=0x00), bytes(8), 1.0 + k * 0.01))
    bus.feed(_frame(frame_id(0x0000, source, 3, destination=0x0F), bytes(8), 3.0))  # to a retarder: fine
    assert bus.kinds() == (["foreign_tsc1"] if foreign else [])
    if foreign:
        assert bus.reports[0].address == source and bus.reports[0].names == (() if name is None else (name,))
        assert bus.reports[0].detail["destination"] == "0x00" and bus.reports[0].t == 1.0


def test_a_burst_of_requests_is_reported_and_a_cab_asking_every_second_is_not():
    bus = _Bus()
    bus.feed(_claim(0x31, CAB, 0.0))
    request = frame_id(PGN_REQUEST, 0x31, 6, destination=0xFF)
    for k in range(60):  # the tractor's cab: one every 1.2 s
        bus.feed(_frame(request, (0xFEE3).to_bytes(3, "little"), k * 1.2))
    assert bus.reports == []
    for k in range(3 * REQUEST_BURST):  # a flood from a tool at 0xF9, in 0.3 s
        bus.feed(
            _frame(frame_id(PGN_REQUEST, 0xF9, 6, destination=0xFF), bytes([k, 0xFE, 0]), 80.0 + k * 0.01)
        )
    (report,) = bus.reports
    assert report.kind == "request_burst" and report.address == 0xF9 and report.names == ()


@pytest.mark.parametrize("data", [b"", ENGINE.to_bytes(8, "little")[:7]])
def test_a_malformed_address_claim_is_counted(data):
    decoder = J1939Decoder()
    decoder.feed(_frame(frame_id(0xEE00, 0x00, 6), data))
    assert decoder.report()["bad_length_address_claim"] == 1 and decoder.malformed() == 1


def test_a_speed_older_than_one_already_differentiated_is_dropped():
    decoder = J1939Decoder(wanted=WANTED_GROUPS)
    pipeline = Pipeline(lambda estimate: None)
    times = [k * 0.1 for k in range(45)] + [1.0, 4.4, 4.5]  # after two batches of 20: back, repeat, on
    for t in times:
        pipeline.on_group(decoder.feed(_frame(0x18FEF100, CCVS1_50_KMH, t)))
    pipeline.finish()  # raised before: TVR's window only moves forward
    assert pipeline.speed_out_of_order == 2
