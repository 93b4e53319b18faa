"""The emulated network's behaviour on the bus, driven in simulated time (no sockets)."""

import dataclasses

import numpy as np
import pytest

from bus_profiles import load_bus_profile
from emulator.network import Network
from fume_hil.can_bits import extended_frame_bits
from fume_hil.j1939.dm1 import decode_dm1
from fume_hil.j1939.ids import PGN_DM1, split_id
from fume_hil.j1939.request import request_frame
from fume_hil.j1939.transport import BamReceiver

STATE: dict[str, float] = {}


@pytest.fixture(autouse=True)
def _state(truck_state):
    STATE.clear()
    STATE.update(truck_state)


def _network(profile="lmtv", **ecu_changes):
    profile = load_bus_profile(profile)
    if ecu_changes:
        ecus = {
            name: dataclasses.replace(ecu, **ecu_changes.get(name, {})) for name, ecu in profile.ecus.items()
        }
        profile = dataclasses.replace(profile, ecus=ecus)
    return Network(profile, np.random.default_rng(1))


def _run(network, seconds, start=0.0, feed=()):
    """(time, id, data) of everything the network sends over ``seconds`` of 10 ms ticks."""
    sent = [(start + f.delay_s, f.arbitration_id, f.data) for f in network.start(start, STATE)]
    feed = sorted(feed)
    for step in range(int(seconds / 0.01)):
        t = start + step * 0.01
        while feed and feed[0][0] <= t:
            _, arbitration_id, data = feed.pop(0)
            sent += [
                (t + f.delay_s, f.arbitration_id, f.data)
                for f in network.receive(arbitration_id, data, t, STATE)
            ]
        sent += [(t + f.delay_s, f.arbitration_id, f.data) for f in network.tick(t, STATE)]
    return sorted(sent, key=lambda item: item[0])


def test_every_ecu_claims_its_address_at_start():
    sent = _run(_network(), 0.05)
    claims = {arbitration_id & 0xFF for _, arbitration_id, _ in sent if arbitration_id >> 8 == 0x18EEFF}
    assert claims == {0x00, 0x03, 0x0B, 0x17}


def test_dm1_every_second_one_frame_or_bam_and_the_rates_hold():
    network = _network(
        engine={"dtcs": ((110, 0, 3), (100, 1, 1), (190, 2, 5))}, brakes={"dtcs": ((563, 2, 1),)}
    )
    sent = _run(network, 5.0)
    dm1 = [(t, i, d) for t, i, d in sent if split_id(i).pgn == PGN_DM1]
    brakes = [d for _, i, d in dm1 if i & 0xFF == 0x0B]
    assert len(brakes) == 5 and all(len(d) == 8 for d in brakes)
    assert decode_dm1(brakes[0])[1][0].spn == 563
    receiver, reassembled = BamReceiver(), []
    for t, arbitration_id, data in sent:
        fid = split_id(arbitration_id)
        if fid.pgn == 0xEC00:
            receiver.on_cm(fid.source, fid.destination, data, t)
        elif fid.pgn == 0xEB00:
            done = receiver.on_dt(fid.source, data, t)
            if done is not None:
                reassembled.append(done)
    engine_dm1 = [m for m in reassembled if m.pgn == PGN_DM1]
    assert len(engine_dm1) == 5
    lamps, dtcs = decode_dm1(engine_dm1[0].data)
    assert [(d.spn, d.fmi, d.occurrence) for d in dtcs] == [(110, 0, 3), (100, 1, 1), (190, 2, 5)]
    assert lamps.amber_warning == 1
    eec1 = [t for t, i, _ in sent if split_id(i).pgn == 0xF004]
    assert len(eec1) == 250 and np.allclose(np.diff(eec1), 0.02)


def test_requests_are_answered_broadcast_directed_or_nacked():
    feed = [
        (0.5, *request_frame(0xFEE5, 0xF9)),  # HOURS to everyone: broadcast answer
        (1.0, *request_frame(0xFEE3, 0xF9, destination=0x00)),  # EC1 to the engine: RTS/CTS to 0xF9
        (1.5, *request_frame(0xFEEA, 0xF9, destination=0x0B)),  # VW: one frame per axle
        (2.0, *request_frame(0xFEC1, 0xF9, destination=0x03)),  # a group the transmission lacks: NACK
    ]
    sent = _run(_network(), 2.5, feed=feed)
    after = lambda t0: [(i, d) for t, i, d in sent if t0 <= t < t0 + 0.3]  # noqa: E731
    hours = [d for i, d in after(0.5) if split_id(i).pgn == 0xFEE5]
    assert len(hours) == 1 and int.from_bytes(hours[0][:4], "little") * 0.05 == 2150.0
    rts = [d for i, d in after(1.0) if i == 0x1CECF900]
    assert rts and rts[0][0] == 0x10 and int.from_bytes(rts[0][1:3], "little") == 40
    axles = [d[0] for i, d in after(1.5) if split_id(i).pgn == 0xFEEA]
    assert axles == [0x10, 0x20]
    nack = [d for i, d in after(2.0) if split_id(i).pgn == 0xE800]
    assert nack and nack[0][0] == 1 and nack[0][4] == 0xF9 and nack[0][5:] == bytes([0xC1, 0xFE, 0x00])


def test_an_ecu_that_loses_its_address_to_a_lower_name_goes_quiet():
    spoof = (0.3, 0x18EEFF0B, (1).to_bytes(8, "little"))  # NAME 1 beats any real NAME
    sent = _run(_network(), 1.0, feed=[spoof])
    cannot_claim = [d for t, i, d in sent if i == 0x18EEFFFE]
    assert cannot_claim, "the brakes ECU must announce Cannot Claim"
    late_ebc1 = [t for t, i, _ in sent if split_id(i).pgn == 0xF001 and t > 0.35]
    assert late_ebc1 == []


def test_stress_profile_fills_the_bus_to_its_target_load():
    sent = _run(_network("mrap_stress"), 3.0)
    bits = sum(extended_frame_bits(i, d) for t, i, d in sent if t >= 1.0)
    load = bits / 2.0 / 250_000
    assert 0.75 <= load <= 0.85, load


def test_drop_rate_and_jitter_shape_a_groups_frames():
    network = _network()
    profile = network.profile
    messages = dict(profile.messages)
    messages["EEC1"] = dataclasses.replace(messages["EEC1"], drop_rate=0.1, jitter_s=0.004)
    network = Network(dataclasses.replace(profile, messages=messages), np.random.default_rng(5))
    sent = _run(network, 20.0)
    eec1 = np.array([t for t, i, _ in sent if split_id(i).pgn == 0xF004])
    assert 0.85 * 1000 <= eec1.size <= 0.95 * 1000  # 1000 deadlines in 20 s, a tenth dropped
    offsets = (eec1 - 0.09) % 0.02  # EEC1's deadlines fall on its 10 ms phase, every 20 ms
    offsets = np.where(offsets > 0.015, offsets - 0.02, offsets)
    assert offsets.min() >= -1e-9 and offsets.max() <= 0.004 + 1e-9 and offsets.std() > 0.0005
    assert network.stats.counters["dropped"] == 1000 - eec1.size
