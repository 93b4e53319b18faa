"""Benchmark: a mutation-loop fuzz of the agent's whole chain (J1939 decoding, BAM reassembly, the
estimation pipeline, the health and economy monitors) over frames of a real recording.

Each fuzzed frame is a recorded one, intact or mutated (bits flipped, truncated or lengthened,
another source, another group, reserved bit, 11-bit, remote or error frame, a timestamp that is not
finite or goes back, a duplicate, random transport or address-claim frames). It checks, and exits 1
unless: no exception escaped; every frame has exactly one outcome among the decoder's counters;
the counters of the mutations whose outcome is certain equal the number of those mutations; open
BAM sessions stayed within their cap; memory grew by at most 10 % after the first tenth. The rate is
compared with the same chain over the same number of intact frames, measured in the same run.

    python -m tools.benchmarks.fuzz_decoder [--frames 1000000] [--seed 1] [--duration 300]
"""

from __future__ import annotations

import argparse
import random
import re
import resource
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import can

from fume_agent.bus_input import recorded_frames
from fume_agent.chain import AgentChain
from fume_agent.installations import installation
from fume_hil.j1939 import frame_id
from fume_hil.j1939.ids import PGN_ADDRESS_CLAIMED, PGN_TP_CM, PGN_TP_DT
from fume_hil.j1939.transport import MAX_BAM_SESSIONS
from tools.processes import record_afap

EDP_BIT = 1 << 25
MAX_GROWTH = 0.10
# The decoder counter each of these mutations must land in, whatever the frame was.
CERTAIN = {
    "edp_bit": "reserved_edp_bit",
    "standard_id": "not_j1939",
    "remote": "not_j1939",
    "error": "error_frames",
    "nan_time": "timestamp_not_finite",
}
Mutation = Callable[[random.Random, can.Message], list[can.Message]]


def _copy(frame: can.Message, **changes: object) -> can.Message:
    fields = {
        "timestamp": frame.timestamp,
        "arbitration_id": frame.arbitration_id,
        "data": frame.data,
        "is_extended_id": True,
    }
    fields.update(changes)
    return can.Message(**fields)


def _flip_bits(rng: random.Random, frame: can.Message) -> list[can.Message]:
    data = bytearray(frame.data)
    for _ in range(rng.randint(1, 8)):
        if data:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    return [_copy(frame, data=bytes(data))]


def _random_tp(rng: random.Random, frame: can.Message) -> list[can.Message]:
    pgn = rng.choice((PGN_TP_CM, PGN_TP_DT))
    source = rng.choice((0x00, 0x03, 0x0B, rng.randrange(256)))
    return [_copy(frame, arbitration_id=frame_id(pgn, source, 7), data=rng.randbytes(rng.randint(0, 8)))]


MUTATIONS: dict[str, Mutation] = {
    "intact": lambda rng, f: [f],
    "bit_flip": _flip_bits,
    "truncated": lambda rng, f: [_copy(f, data=f.data[: rng.randrange(max(len(f.data), 1))])],
    "lengthened": lambda rng, f: [_copy(f, data=bytes(f.data) + rng.randbytes(rng.randint(1, 56)))],
    "other_source": lambda rng, f: [_copy(f, arbitration_id=(f.arbitration_id & ~0xFF) | rng.randrange(256))],
    "random_id": lambda rng, f: [_copy(f, arbitration_id=rng.getrandbits(29) & ~EDP_BIT)],
    "edp_bit": lambda rng, f: [_copy(f, arbitration_id=f.arbitration_id | EDP_BIT)],
    "standard_id": lambda rng, f: [_copy(f, arbitration_id=f.arbitration_id & 0x7FF, is_extended_id=False)],
    "remote": lambda rng, f: [_copy(f, is_remote_frame=True, data=b"")],
    "error": lambda rng, f: [_copy(f, is_error_frame=True)],
    "nan_time": lambda rng, f: [_copy(f, timestamp=float("nan"))],
    "time_backwards": lambda rng, f: [_copy(f, timestamp=f.timestamp - rng.uniform(0.0, 100.0))],
    "duplicate": lambda rng, f: [f, f],
    "random_transport": _random_tp,
    # Claims from the upper addresses only: the fuzz should keep reaching the recorded ECUs' groups as
    # their own NAMEs' (a lower NAME taking 0x00 would make them another node's).
    "random_claim": lambda rng, f: [
        _copy(
            f,
            arbitration_id=frame_id(PGN_ADDRESS_CLAIMED, rng.randrange(0x80, 0xFE), 6),
            data=rng.randbytes(8),
        )
    ],
}
# Intact frames most often, so decoding and a fair share of 7-frame BAMs get through whole.
WEIGHTS = {name: 130 if name == "intact" else 4 for name in MUTATIONS}  # 30 % mutated


def _rss_mb() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * resource.getpagesize() / 1e6


def _seeds(seeds: list[can.Message], count: int) -> Iterator[can.Message]:
    """The recording over and over, each pass later in time than the last (so it stays monotonic)."""
    span = seeds[-1].timestamp - seeds[0].timestamp + 1.0
    for k in range(count):
        lap, index = divmod(k, len(seeds))
        frame = seeds[index]
        yield _copy(frame, timestamp=frame.timestamp + lap * span) if lap else frame


def _by_reason(counts: Counter[str]) -> Counter[str]:
    """Counters that name a source address, summed over the addresses."""
    summed: Counter[str] = Counter()
    for reason, count in counts.items():
        summed[re.sub(r"_(from_)?0x[0-9a-f]{2}$", "", reason)] += count
    return summed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000, help="frames to fuzz (default 1,000,000)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float, default=300.0, help="seconds of recording to mutate")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "seed.blf"
        print(f"recording {args.duration:.0f} s of hhddt_transient at --afap ...", flush=True)
        record_afap(log, "--cycle", "hhddt_transient", "--duration", str(args.duration))
        seeds = list(recorded_frames(log))

    baseline = AgentChain(installation("lmtv"))
    started = time.process_time()
    for frame in _seeds(seeds, args.frames):
        baseline.feed(frame)
    baseline.finish()
    baseline_s = time.process_time() - started

    rng = random.Random(args.seed)
    names, weights = list(MUTATIONS), [WEIGHTS[name] for name in MUTATIONS]
    chain = AgentChain(installation("lmtv"))
    applied: Counter[str] = Counter()
    escaped: Counter[str] = Counter()
    first_traceback = ""
    fed = 0
    most_sessions = 0
    warm_rss = 0.0
    started = time.process_time()
    for k, seed in enumerate(_seeds(seeds, args.frames)):
        name = rng.choices(names, weights)[0]
        applied[name] += 1
        for frame in MUTATIONS[name](rng, seed):
            fed += 1
            try:
                chain.feed(frame)
            except Exception as err:  # the finding this benchmark exists to make
                escaped[type(err).__name__] += 1
                first_traceback = first_traceback or traceback.format_exc()
        if k % 1000 == 0:
            most_sessions = max(most_sessions, chain.decoder.bam.open_sessions)
        if k == args.frames // 10:
            warm_rss = _rss_mb()
    try:
        chain.finish()
    except Exception as err:
        escaped[type(err).__name__] += 1
        first_traceback = first_traceback or traceback.format_exc()
    fuzz_s = time.process_time() - started
    end_rss = _rss_mb()

    decoder = chain.decoder
    counts = decoder.counters
    expected: Counter[str] = Counter()
    for name, reason in CERTAIN.items():
        expected[reason] += applied[name]
    print(f"\nmutations ({sum(applied.values()):,} recorded frames, {fed:,} frames fed):")
    for name in names:
        print(f"  {name:<18} {applied[name]:>9,}")
    print("decoder outcomes (frames by the one counter each ends in; sources summed):")
    for reason, count in sorted(_by_reason(counts).items()):
        mark = ""
        if reason in expected:
            mark = "  = expected" if count == expected[reason] else f"  != expected {expected[reason]:,}"
        print(f"  {reason:<34} {count:>9,}{mark}")
    print("transport reassembly:")
    for reason, count in sorted(decoder.bam.counters.items()):
        print(f"  {reason:<34} {count:>9,}")

    failures = []
    if escaped:
        failures.append(f"exceptions escaped: {dict(escaped)}\n{first_traceback}")
    if counts["frames"] != fed or decoder.unaccounted() != 0:
        failures.append(f"frames fed {fed}, counted {counts['frames']}, unaccounted {decoder.unaccounted()}")
    failures += [
        f"{reason}: {counts[reason]} counted, {count} expected"
        for reason, count in expected.items()
        if counts[reason] != count
    ]
    if most_sessions > MAX_BAM_SESSIONS:
        failures.append(f"{most_sessions} BAM sessions open at once (cap {MAX_BAM_SESSIONS})")
    growth = end_rss / warm_rss - 1.0
    if growth > MAX_GROWTH:
        failures.append(f"memory grew {100 * growth:.1f} % after warm-up (limit {100 * MAX_GROWTH:.0f} %)")
    print(
        f"\nfuzzed {fed:,} frames in {fuzz_s:.1f} s CPU = {fed / fuzz_s:,.0f} frames/s "
        f"({fed / fuzz_s / (args.frames / baseline_s):.2f} x the intact baseline, "
        f"{args.frames / baseline_s:,.0f} frames/s); exceptions escaped {sum(escaped.values())}; "
        f"malformed {decoder.malformed():,}, security reports {len(chain.security.reports):,}, unaccounted "
        f"{decoder.unaccounted()}; most BAM sessions open {most_sessions} (cap {MAX_BAM_SESSIONS}); "
        f"RSS {warm_rss:.1f} MB after warm-up, {end_rss:.1f} MB at the end ({100 * growth:+.1f} %)"
    )
    for failure in failures:
        print(f"FAIL: {failure}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
