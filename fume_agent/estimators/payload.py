"""A mass filter that notices a payload change at a stop.

Forgetting alone would take the filter's whole memory (minutes of driving) to move to a new mass. So
after every stop long enough to load or unload, a candidate is forked from the filter with its mass
reopened (:func:`~fume_agent.estimators.mass.reopen_mass`), and both run on the same samples. Each
scores its a-priori errors; the predictive likelihood charges the candidate for its uncertainty, so
it only wins when the old mass fails to explain the new driving. The candidate is adopted when its
log-likelihood leads by :data:`ADOPT_LOG_RATIO`, and dropped after :data:`DECIDE_SAMPLES` accepted
samples without doing so (the payload did not change, or too little to matter).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from fume_agent.estimators.joint_grade import JointSamples, joint_grade_update
from fume_agent.estimators.mass import (
    DEFAULT_DRIFT,
    ParameterState,
    kalman_update,
    reopen_mass,
    rls_update,
)

FilterKind = Literal["kalman", "rls"]
FILTER_KINDS: tuple[FilterKind, ...] = ("kalman", "rls")
# Residuals 0.1 s apart are correlated (the derivative is smooth over ~1 s), so the log-likelihood
# overstates the evidence several times. Unchanged payloads kept the candidate 2 to 6 behind;
# a 22 % unload led by 6 within 13 s of driving (at 12 it took 90 s).
ADOPT_LOG_RATIO = 6.0
DECIDE_SAMPLES = 900  # 90 s of valid excitation


@dataclass
class PayloadAwareFilter:
    kind: FilterKind
    state: ParameterState
    drift: np.ndarray = field(default_factory=lambda: DEFAULT_DRIFT)
    candidate: ParameterState | None = None
    changes: int = 0  # candidates adopted
    _forked_at: int = 0

    def update(
        self,
        phi: np.ndarray,
        accel: np.ndarray,
        valid: np.ndarray,
        joint: JointSamples | None = None,
    ) -> np.ndarray:
        """Run samples through the filter (and a pending candidate); returns the filter's θ track.

        ``joint``: grade estimated with mass (Kalman only), what each sample may teach
        (estimators/joint_grade.py); ``valid`` then is not used."""
        track, self.state = self._step(phi, accel, valid, self.state, joint)
        if self.candidate is not None:
            _, self.candidate = self._step(phi, accel, valid, self.candidate, joint)
            if self.candidate.log_likelihood - self.state.log_likelihood > ADOPT_LOG_RATIO:
                self.state, self.candidate = self.candidate, None
                self.changes += 1
            elif self.candidate.accepted - self._forked_at >= DECIDE_SAMPLES:
                self.candidate = None
        return track

    def parked(self) -> None:
        """The vehicle was stopped long enough for its payload to change: fork a candidate."""
        self.state = replace(self.state, log_likelihood=0.0)
        self.candidate = reopen_mass(self.state)
        self._forked_at = self.state.accepted

    def _step(
        self,
        phi: np.ndarray,
        accel: np.ndarray,
        valid: np.ndarray,
        state: ParameterState,
        joint: JointSamples | None,
    ) -> tuple[np.ndarray, ParameterState]:
        if joint is not None:
            if self.kind != "kalman":
                raise ValueError("only the Kalman filter can follow a joint grade")
            return joint_grade_update(phi, accel, joint, state, self.drift)
        if self.kind == "kalman":
            return kalman_update(phi, accel, valid, state, self.drift)
        return rls_update(phi, accel, valid, state)
