"""Gaps in a stream's sequence numbers: counted per stream, a restart of the publisher told apart."""

from fume_hil.streams import SequenceGaps


def test_missing_samples_gaps_and_restarts_are_counted_per_stream():
    gaps = SequenceGaps()
    for seq in (0, 1, 2, 5, 6, 9):  # 3, 4 and 7, 8 never arrived
        gaps.observe("lmtv/truth/speed_mps", seq)
    for seq in (0, 1, 0, 1, 2):  # the publisher started again after 1
        gaps.observe("lmtv/estimate/mass_kg", seq)
    assert gaps.missing == {"lmtv/truth/speed_mps": 4}
    assert gaps.gaps == {"lmtv/truth/speed_mps": 2}
    assert gaps.restarts == {"lmtv/estimate/mass_kg": 1}
    assert gaps.report() == {
        "missing_samples": 4,
        "gaps": 2,
        "sequence_restarts": 1,
        "missing_by_stream": {"lmtv/truth/speed_mps": 4},
    }
