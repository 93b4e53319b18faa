"""5 % of the bus's frames lost (``fume lose-frames``): the agent's estimates still meet issue 5's accuracy
floors, from a recording replayed through it."""

from __future__ import annotations

import pytest

from fume_hil.errors import InputError
from fume_hil.streams import read_jsonl
from hil_tests.test_accuracy_floors import MASS_FLOOR_PCT, PUBLISHED_GRADE_FLOOR_PCT
from tools.lose_frames import lose_frames
from tools.processes import prior_mass_args, record_afap, replay_offline
from tools.scoring import by_name, grade_rms_pct, mass_error_at_excitation

LOSS = 0.05
RUN_S = 720  # of the hilly tactical course: ~150 s of valid excitation, 120 s needed


def test_estimates_meet_the_floors_with_5_percent_of_frames_lost(tmp_path):
    log, truth_path = tmp_path / "run.blf", tmp_path / "run.truth.jsonl"
    record_afap(
        log,
        *("--vehicle", "lmtv", "--cycle", "tactical:2", "--payload-kg", "2041", "--seed", "4"),
        *("--duration", str(RUN_S), "--truth", str(truth_path)),
    )
    lossy = tmp_path / "lossy.blf"
    read, kept = lose_frames(log, lossy, LOSS, seed=1)
    assert abs((read - kept) / read - LOSS) < 0.005
    estimates_path = tmp_path / "estimates.jsonl"
    prior = prior_mass_args("lmtv", 2041, 0.2)  # 20 % off: the floor holds only if the mass was learned
    replay_offline(lossy, "lmtv", "--estimates", str(estimates_path), *prior, timeout_s=600)
    truth, estimates = by_name(read_jsonl(truth_path)), by_name(read_jsonl(estimates_path))
    (mass_error_pct,) = mass_error_at_excitation(truth, estimates, (120,))
    grade_pct = grade_rms_pct(truth, estimates, at="t_sim")  # what a live user of it gets (measured 0.33 %)
    print(
        f"{read - kept} of {read} frames lost: mass@120s {mass_error_pct:+.2f} %, grade RMS {grade_pct:.3f} %"
    )
    assert abs(mass_error_pct) <= MASS_FLOOR_PCT
    assert grade_pct <= PUBLISHED_GRADE_FLOOR_PCT


@pytest.mark.parametrize(
    ("share", "burst", "field"), [(1.0, 1, "--share"), (-0.1, 1, "--share"), (0.05, 0, "--burst")]
)
def test_impossible_loss_is_refused(tmp_path, share, burst, field):
    with pytest.raises(InputError, match=field):
        lose_frames(tmp_path / "absent.blf", tmp_path / "out.blf", share, burst)
    assert not list(tmp_path.iterdir())
