"""Property-based fuzzing of J1939 decoding and BAM reassembly: whatever arrives, nothing raises, every
frame is accounted for by exactly one counter, and open transport sessions stay within their cap.

The long run (a million mutated frames from a real recording) is ``tools/benchmarks/fuzz_decoder.py``.
"""

import math

import can
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from bus_profiles import load_database
from fume_agent.decoder import J1939Decoder
from fume_agent.health import HealthConfig, HealthMonitor
from fume_agent.pipeline import Pipeline
from fume_hil.j1939 import frame_id, split_id
from fume_hil.j1939.ids import PGN_DM1
from fume_hil.j1939.transport import (
    CM_ABORT,
    CM_BAM,
    CM_RTS,
    MAX_BAM_SESSIONS,
    MAX_SIZE,
    MIN_SIZE,
    BamReceiver,
    bam_frames,
    cm_pgn,
)

KNOWN_PGNS = sorted({(message.frame_id >> 8) & 0x3FFFF for message in load_database().messages})
# Groups the decoder routes somewhere other than "unknown": the DBC's, transport, claims, requests, DM1.
INTERESTING_PGNS = [*KNOWN_PGNS, 0xEC00, 0xEB00, 0xEE00, 0xEA00, PGN_DM1]

timestamps = st.one_of(
    st.floats(min_value=0.0, max_value=1e4),
    st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1.7e9]),
)
sources = st.one_of(st.sampled_from([0x00, 0x03, 0x0B, 0x17, 0xFE, 0xFF]), st.integers(0, 0xFF))


@st.composite
def frames(draw: st.DrawFn) -> can.Message:
    kind = draw(st.sampled_from(["known", "known", "known", "any", "error", "standard", "remote"]))
    if kind == "known":
        pgn = draw(st.sampled_from(INTERESTING_PGNS))
        edp = draw(st.sampled_from([0, 0, 0, 1])) << 25
        arbitration_id = edp | frame_id(pgn, draw(sources), draw(st.integers(0, 7)), draw(sources))
    else:
        arbitration_id = draw(st.integers(0, 0x1FFFFFFF if kind != "standard" else 0x7FF))
    return can.Message(
        arbitration_id=arbitration_id,
        data=draw(st.binary(min_size=0, max_size=64 if kind == "any" else 8)),
        timestamp=draw(timestamps),
        is_extended_id=kind != "standard",
        is_error_frame=kind == "error",
        is_remote_frame=kind == "remote",
    )


@st.composite
def transport_sessions(draw: st.DrawFn) -> list[can.Message]:
    """Broadcasts from a few sources, interleaved, some intact and some mangled: packets dropped,
    repeated, swapped or overwritten, announcements replaced by random ones, data late."""
    timed: list[tuple[float, int, bytes]] = []
    for _ in range(draw(st.integers(1, 6))):
        source = draw(st.sampled_from([0x00, 0x03, 0x0B, 0xFE]))
        pgn = draw(st.sampled_from(INTERESTING_PGNS))
        payload = draw(st.binary(min_size=MIN_SIZE, max_size=60))
        start = draw(st.floats(0.0, 3.0))
        frames = [[start + f.delay_s, f.arbitration_id, f.data] for f in bam_frames(pgn, payload, source)]
        for _ in range(draw(st.integers(0, 3))):
            k = draw(st.integers(0, len(frames) - 1))
            mutation = draw(st.sampled_from(["drop", "repeat", "swap", "overwrite", "late", "announce"]))
            if mutation == "drop" and len(frames) > 1:
                del frames[k]
            elif mutation == "repeat":
                frames.insert(k, list(frames[k]))
            elif mutation == "swap" and k + 1 < len(frames):
                frames[k][2], frames[k + 1][2] = frames[k + 1][2], frames[k][2]
            elif mutation == "overwrite":
                frames[k][2] = draw(st.binary(min_size=0, max_size=8))
            elif mutation == "late":
                for later in frames[k:]:
                    later[0] += 1.0
            elif mutation == "announce":
                control = draw(st.sampled_from([CM_BAM, CM_RTS, CM_ABORT, 0x42]))
                frames[0][2] = bytes([control]) + draw(st.binary(min_size=7, max_size=7))
        timed += [(t, arbitration_id, bytes(data)) for t, arbitration_id, data in frames]
    timed.sort(key=lambda frame: frame[0])
    return [can.Message(arbitration_id=i, data=data, timestamp=t) for t, i, data in timed]


def _agent() -> tuple[J1939Decoder, Pipeline, HealthMonitor]:
    decoder = J1939Decoder()
    pipeline = Pipeline(lambda estimate: None)
    health = HealthMonitor(lambda name, value, t, extra: None, HealthConfig(0.9, 250.0))
    decoder.raw_handlers[PGN_DM1] = health.on_dm1
    return decoder, pipeline, health


def _check(decoder: J1939Decoder, fed: int) -> None:
    assert decoder.counters["frames"] == fed
    assert decoder.unaccounted() == 0, decoder.report()
    assert decoder.bam.open_sessions <= MAX_BAM_SESSIONS


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(frames(), min_size=1, max_size=60))
def test_arbitrary_frames_never_raise_and_are_all_accounted_for(batch):
    decoder, pipeline, health = _agent()
    for frame in batch:
        group = decoder.feed(frame)
        if group is not None:
            assert all(v is None or math.isfinite(v) for v in group.values.values())
            pipeline.on_group(group)
            health.on_group(group)
    pipeline.finish()
    _check(decoder, len(batch))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(transport_sessions())
def test_mangled_transport_sessions_reassemble_only_what_was_announced(batch):
    decoder, _, _ = _agent()
    for frame in batch:
        decoder.feed(frame)
    _check(decoder, len(batch))
    receiver = BamReceiver()  # the same frames straight into reassembly, to see what comes out
    announced: dict[int, set[tuple[int, int]]] = {}
    for frame in batch:
        fid = split_id(frame.arbitration_id)
        if fid.pgn == 0xEC00:
            data = bytes(frame.data)
            if len(data) == 8:
                announced.setdefault(fid.source, set()).add((cm_pgn(data), data[1] | data[2] << 8))
            receiver.expire(frame.timestamp)  # as the decoder does on every announcement
            receiver.on_cm(fid.source, fid.destination, data, frame.timestamp)
            continue
        done = receiver.on_dt(fid.source, bytes(frame.data), frame.timestamp)
        if done is not None:
            assert (done.pgn, len(done.data)) in announced[fid.source]
            assert MIN_SIZE <= len(done.data) <= MAX_SIZE and fid.source < 0xFE
            event("reassembled")
    assert receiver.counters == decoder.bam.counters
