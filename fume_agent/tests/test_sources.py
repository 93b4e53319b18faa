"""The source watch: a silent ECU is reported within three periods of its fastest group, once, and
again when it is heard; memory stays bounded whatever identifiers arrive."""

from __future__ import annotations

import can

from fume_agent.sources import LOST_AFTER_PERIODS, MAX_GROUPS, SourceWatch


def _frame(t: float, pgn: int, source: int) -> can.Message:
    return can.Message(timestamp=t, arbitration_id=(6 << 26) | (pgn << 8) | source, data=bytes(8))


class _Reports(list):
    def __call__(self, name: str, value: float, t: float, extra: dict) -> None:
        self.append((name, value, round(t, 4), extra))


def _traffic(watch: SourceWatch, until_s: float) -> None:
    """The transmission (0x03) sends ETC1 every 10 ms, the engine (0x00) EEC1 every 20 ms, ET1 every 1 s."""
    for step in range(int(until_s / 0.01)):
        t = step * 0.01
        watch.on_frame(_frame(t, 0xF002, 0x03))
        if step % 2 == 0:
            watch.on_frame(_frame(t, 0xF004, 0x00))
        if step % 100 == 0:
            watch.on_frame(_frame(t, 0xFEEE, 0x00))


def test_each_source_is_lost_after_twice_its_fastest_period_and_heard_again():
    reports = _Reports()
    watch = SourceWatch(reports)
    _traffic(watch, 3.0)
    assert reports == []  # steady traffic: nothing lost
    last = 2.99
    watch.check(last + LOST_AFTER_PERIODS * 0.01 + 0.001)
    assert [r[:2] for r in reports] == [("source/03", 1.0)]
    assert abs(reports[0][3]["period_s"] - 0.01) < 1e-3
    watch.check(last + 0.045)  # the engine's silence passes twice EEC1's 20 ms (its ET1 is slower)
    assert [r[:2] for r in reports] == [("source/03", 1.0), ("source/00", 1.0)]
    watch.check(last + 5.0)
    assert len(reports) == 2  # reported once per loss
    watch.on_frame(_frame(last + 5.0, 0xF002, 0x03))
    assert reports[-1][:2] == ("source/03", 0.0) and reports[-1][3]["silent_s"] == 5.0
    assert "0x03 heard (1 lost, " in watch.describe() and "0x00 LOST" in watch.describe()


def test_a_reader_behind_the_bus_is_not_a_silent_bus():
    """Frames read late carry their receive times: silence is judged against the newest frame."""
    reports = _Reports()
    watch = SourceWatch(reports)
    _traffic(watch, 1.0)
    for step in range(100, 200):  # a backlog read in one go, long after it arrived
        watch.on_frame(_frame(step * 0.01, 0xF002, 0x03))
        watch.on_frame(_frame(step * 0.01, 0xF004, 0x00))
    assert reports == []


def test_a_source_without_a_period_is_never_lost():
    reports = _Reports()
    watch = SourceWatch(reports)
    watch.on_frame(_frame(0.0, 0xEE00, 0x25))  # an address claim, once
    watch.check(100.0)
    assert reports == []


def test_identifiers_beyond_the_cap_are_counted_not_kept():
    watch = SourceWatch(_Reports())
    for pgn in range(MAX_GROUPS + 500):
        watch.on_frame(_frame(pgn * 1e-4, pgn & 0x3FFFF, pgn & 0xFF))
    assert watch.untracked == 500
    assert watch.tracked == MAX_GROUPS
