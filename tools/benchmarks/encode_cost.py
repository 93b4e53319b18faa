"""Benchmark: the emulator's cost per frame to build a parameter group, against cantools measured in the
same run. "group" is everything the emulator does per frame (sensor models, quantization, not-available
codes, packing); the baseline is cantools' plain ``Message.encode`` of the same physical values, which
does the packing alone. "pack" compares only the packing: the emulator's precompiled packer against
``Message.encode(raw, scaling=False, padding=True)``.

    python -m tools.benchmarks.encode_cost
"""

from __future__ import annotations

import sys
import timeit
from collections.abc import Callable

import numpy as np

from bus_profiles import load_bus_profile, load_database
from emulator.cycles import load_cycle
from emulator.ecus import GroupEncoder
from emulator.plant import open_plant
from emulator.runner import Emulation, RunSettings
from emulator.vehicles import load_vehicle

REPEATS = 20_000
GROUPS = ("EEC1", "CCVS1", "ETC1", "VDC2", "EC1")


def _per_call(work: Callable[[], object]) -> float:
    return min(timeit.repeat(work, number=REPEATS, repeat=3)) / REPEATS


def main() -> int:
    profile = load_bus_profile("lmtv")
    with open_plant("builtin") as plant:
        settings = RunSettings(load_vehicle("lmtv"), profile, load_cycle("hhddt_transient"), 1500.0, seed=1)
        state = Emulation(settings, plant).state
    rng = np.random.default_rng(0)
    database = load_database()
    header = ("group", "emulator group", "cantools encode", "ratio", "pack", "cantools raw")
    print("  " + " ".join(f"{h:>{w}}" for h, w in zip(header, (6, 15, 16, 6, 9, 13), strict=True)))
    group_ratios, pack_ratios = [], []
    for name in GROUPS:
        message = database.get_message_by_name(name)
        encoder = GroupEncoder(message, profile.sensors)
        raws = encoder.raw_values(state, rng)
        physical = message.decode(message.encode(raws, scaling=False, padding=True, strict=False))
        ours = _per_call(lambda e=encoder: e.encode(state, rng))
        plain = _per_call(lambda m=message, p=physical: m.encode(p, padding=True, strict=False))
        pack = _per_call(lambda e=encoder, r=raws: e.pack(r))
        raw = _per_call(lambda m=message, r=raws: m.encode(r, scaling=False, padding=True, strict=False))
        group_ratios.append(ours / plain)
        pack_ratios.append(pack / raw)
        print(
            f"  {name:<6} {1e6 * ours:12.2f} µs {1e6 * plain:13.2f} µs {ours / plain:6.2f} "
            f"{1e6 * pack:6.2f} µs {1e6 * raw:10.2f} µs"
        )
    print(
        f"whole group per frame / cantools Message.encode: median {np.median(group_ratios):.2f}; "
        f"packing alone / cantools raw encode: median {np.median(pack_ratios):.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
