"""One monitored residual: blocks of samples, a healthy calibration, a CUSUM and the alarm's life cycle.

Residual samples at 2-50 Hz are strongly autocorrelated (the same hill, the same gear), so the
detector runs on block means over a fixed amount of qualifying time instead: that makes the blocks
nearly independent, which is what the CUSUM's false-alarm arithmetic assumes. The first blocks after
the residual's model is learned calibrate it (mean and standard deviation of blocks the model was not
fitted on); from then on each block's z-score goes to the CUSUM.

Where the healthy mean is a range rather than a level (a regulated temperature, which a controller
holds anywhere in its band as the load asks), the channel is given the range's edge: the CUSUM then
measures from the worst healthy mean, max(calibrated level, edge) for an upward fault, and since its
run length only grows as the true mean moves away from its reference, the stated ARL0 is the least
it gives anywhere in the range (the "acceptable level" design of Page's scheme).

Where the residual's model has parameters known only to within a standard deviation (the learned
mass and resistance), the calibration's mean holds their error at the calibration's operating point,
and elsewhere the error differs by the parameters' errors times the change in the residual's
sensitivity to them: a mass 1 % heavy calibrated on a long climb reads as a torque surplus on the
flat. Each sample then comes with its sensitivities; the block's variance adds
Σ (σ_j · (s_j − s_j at calibration))², so blocks far from where the channel calibrated weigh less.

Where the healthy level is a floor plus loads that switch on and off unannounced (the accessories an
idling engine drives: the air compressor loads after the brakes have used air, the A/C and the fan
cycle; none of them on every bus), the healthy mean is a range too, but one whose width only the
truck can tell. It is learned from the level's changes within one stretch of operation (a stop,
which the owner marks with :meth:`Channel.new_segment`): inside a stop wear cannot change, so the
spread of a stop's block levels is accessories switching, and the widest seen is the range's width.
The CUSUM then measures from the range's top, as for a band's edge; so that the switching does not
count as spread either, such a channel calibrates on the median block and on the spread between
successive blocks, which one switch moves only once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fume_agent.health.detectors import CusumState, cusum
from fume_agent.state_json import finite_number, optional_array, optional_list, optional_number

# name, value, t_sim, extra fields
Emit = Callable[[str, float, float, dict[str, Any]], None]


@dataclass(frozen=True)
class ChannelSpec:
    name: str  # the alarm goes out as health/<name>
    direction: int  # +1: the fault raises the residual; -1: it lowers it
    block_s: float  # qualifying seconds per block
    unit: str
    # Shifts smaller than this (in the residual's unit) are not worth an alarm: the standard deviation
    # used never falls below it, which also covers a calibration that happened to be quiet.
    sigma_floor: float
    calibration_blocks: int = 12
    # The shift, in block standard deviations, the CUSUM is tuned to find fastest: k is half of it.
    design_shift: float = 1.0
    # The healthy level is a floor plus switching loads, their range learned within segments (see above).
    switching_loads: bool = False

    @property
    def cusum_k(self) -> float:
        return self.design_shift / 2


@dataclass
class Block:
    start: float
    end: float
    mean: float
    sensitivity: np.ndarray | None  # the block's mean sensitivity to each model parameter


@dataclass(frozen=True)
class Calibration:
    """What a channel has learned, for a checkpoint: its healthy level and spread (None while it is still
    calibrating, on the blocks kept here), and its counts. The CUSUM's evidence is not kept: its block
    times belong to the process that gathered it, and a resumed channel starts from zero."""

    mean: float | None
    sigma: float | None
    reference_sensitivity: np.ndarray | None
    parameter_sigma: np.ndarray | None
    blocks: tuple[Block, ...]  # the calibration's own, while calibrating
    raised: int
    monitored: int
    switching_span: float = 0.0  # the widest spread of levels seen within one segment

    def to_json(self) -> dict[str, Any]:
        return {
            "mean": self.mean,
            "sigma": self.sigma,
            "reference_sensitivity": optional_list(self.reference_sensitivity),
            "parameter_sigma": optional_list(self.parameter_sigma),
            "blocks": [[b.start, b.end, b.mean, optional_list(b.sensitivity)] for b in self.blocks],
            "raised": self.raised,
            "monitored": self.monitored,
            "switching_span": self.switching_span,
        }

    @classmethod
    def from_json(cls, body: dict[str, Any]) -> Calibration:
        """The calibration :meth:`to_json` wrote; ValueError when it is not one."""
        mean, sigma = optional_number(body["mean"]), optional_number(body["sigma"])
        if (mean is None) != (sigma is None) or (sigma is not None and sigma <= 0):
            raise ValueError("mean and a positive sigma go together")
        blocks = tuple(
            Block(
                finite_number(start), finite_number(end), finite_number(level), optional_array(sens, (None,))
            )
            for start, end, level, sens in body["blocks"]
        )
        return cls(
            mean,
            sigma,
            optional_array(body["reference_sensitivity"], (None,)),
            optional_array(body["parameter_sigma"], (None,)),
            blocks,
            int(body["raised"]),
            int(body["monitored"]),
            finite_number(body.get("switching_span", 0.0)),  # absent from checkpoints before issue 20
        )


class BlockAccumulator:
    """Sums samples until ``block_s`` seconds of qualifying operation make a block."""

    def __init__(self, block_s: float) -> None:
        self.block_s = block_s
        self._sum = self._weight = 0.0
        self._sensitivity_sum: np.ndarray | None = None
        self._start: float | None = None

    def add(self, t: float, value: float, weight_s: float, sensitivity: np.ndarray | None) -> Block | None:
        """The block this sample completes, if it does; a sample that is not a finite number is left out."""
        if not math.isfinite(value):
            return None
        if self._start is None:
            self._start = t
        self._sum += value * weight_s
        self._weight += weight_s
        if sensitivity is not None:
            weighted = sensitivity * weight_s
            self._sensitivity_sum = (
                weighted if self._sensitivity_sum is None else self._sensitivity_sum + weighted
            )
        if self._weight < self.block_s - 1e-9:
            return None
        total = self._sensitivity_sum
        block = Block(
            self._start, t, self._sum / self._weight, None if total is None else total / self._weight
        )
        self._sum = self._weight = 0.0
        self._sensitivity_sum = None
        self._start = None
        return block


class Channel:
    def __init__(self, spec: ChannelSpec, h: float, emit: Emit, healthy_edge: float | None = None) -> None:
        """``h``: the CUSUM's threshold (its k is the spec's); ``healthy_edge``: the farthest a healthy
        mean can sit in the fault's direction, if known."""
        self.spec = spec
        self.healthy_edge = healthy_edge
        self.h = h
        self._emit = emit
        self._blocks = BlockAccumulator(spec.block_s)
        self._calibration: list[Block] = []
        self._reference_sensitivity: np.ndarray | None = None
        # The model parameters' standard deviations, in the units the sensitivities are per (owner-set).
        self.parameter_sigma: np.ndarray | None = None
        self.mean: float | None = None
        self.sigma: float | None = None
        self._state = CusumState()
        self._starts: list[float] = []  # each monitored block's first sample time, for onsets
        self.switching_span = 0.0
        self._segment: tuple[float, float] | None = None  # the current segment's lowest and highest block
        self.alarm = False
        self.raised = 0
        self.blocks = 0

    @property
    def k(self) -> float:
        return self.spec.cusum_k

    @property
    def quiet(self) -> bool:
        """No evidence of a change: the CUSUM is at zero (or still calibrating)."""
        return self._state.g == 0.0 and not self.alarm

    @property
    def calibrating(self) -> bool:
        return self.mean is None

    def new_segment(self) -> None:
        """The stretch of operation the next samples come from is not the last one's (a new stop)."""
        self._segment = None

    def add(self, t: float, value: float, weight_s: float, sensitivity: np.ndarray | None = None) -> None:
        """One residual sample worth ``weight_s`` seconds of qualifying operation, with its sensitivity to
        each model parameter (residual units per parameter unit) where the model has uncertain ones."""
        block = self._blocks.add(t, value, weight_s, sensitivity)
        if block is not None:
            self._on_block(block)

    def learned(self) -> Calibration:
        return Calibration(
            self.mean,
            self.sigma,
            self._reference_sensitivity,
            self.parameter_sigma,
            tuple(self._calibration) if self.mean is None else (),
            self.raised,
            self.blocks,
            self.switching_span,
        )

    def resume(self, calibration: Calibration) -> None:
        """Carry on from ``calibration`` (see :class:`Calibration`): no block in progress, no alarm."""
        self.restart()
        self.mean, self.sigma = calibration.mean, calibration.sigma
        self._reference_sensitivity = calibration.reference_sensitivity
        self.parameter_sigma = calibration.parameter_sigma
        self._calibration = list(calibration.blocks)
        self.raised, self.blocks = calibration.raised, calibration.monitored
        self.switching_span = calibration.switching_span

    def recalibrate(self, samples: list[tuple[float, float, float, np.ndarray | None]]) -> None:
        """The residual's model moved (a better-learned reference, taken while nothing was suspected):
        the calibration's samples, (t, value, weight_s, sensitivity) as re-evaluated under the new model,
        replace the old ones, so that the healthy level is the new model's at the same operating points."""
        accumulator = BlockAccumulator(self.spec.block_s)
        blocks = [b for b in (accumulator.add(*sample) for sample in samples) if b]
        if len(blocks) >= self.spec.calibration_blocks:
            self._calibrate(blocks[: self.spec.calibration_blocks])

    def restart(self) -> None:
        """The model was re-learned (a payload change, say): calibrate again, drop any alarm."""
        if self.alarm:
            self._clear(self._starts[-1] if self._starts else 0.0)
        self._blocks = BlockAccumulator(self.spec.block_s)
        self._calibration.clear()
        self._reference_sensitivity = None
        self.mean = self.sigma = None
        self._state = CusumState()
        self._starts.clear()
        self._segment = None  # the switching span is the engine's, and stays

    def _calibrate(self, blocks: list[Block]) -> None:
        spec = self.spec
        values = np.array([b.mean for b in blocks])
        sensitivities = [b.sensitivity for b in blocks if b.sensitivity is not None]
        self._reference_sensitivity = (
            np.mean(sensitivities, axis=0) if len(sensitivities) == len(blocks) else None
        )
        level = float(values.mean())
        spread = float(values.std(ddof=1))
        if spec.switching_loads:
            # A switch inside the calibration moves the mean and the spread, not the median or most
            # successive differences: |d| of two N(0, σ²) blocks has median 0.954 σ.
            level = float(np.median(values))
            spread = float(np.median(np.abs(np.diff(values)))) / 0.954
        if self.healthy_edge is not None:
            level = spec.direction * max(spec.direction * level, spec.direction * self.healthy_edge)
        self.mean = level
        self.sigma = max(spread, spec.sigma_floor)

    def _learn_switching(self, level: float) -> None:
        low, high = (level, level) if self._segment is None else self._segment
        self._segment = (min(low, level), max(high, level))
        self.switching_span = max(self.switching_span, self._segment[1] - self._segment[0])

    def _on_block(self, block: Block) -> None:
        spec = self.spec
        if spec.switching_loads:
            self._learn_switching(block.mean)
        if self.mean is None:
            self._calibration.append(block)
            if len(self._calibration) >= spec.calibration_blocks:
                self._calibrate(self._calibration)
                self._emit(
                    f"calibration/{spec.name}",
                    self.mean,
                    block.end,
                    {"sigma": self.sigma, "unit": spec.unit, "h": self.h, "k": self.k},
                )
            return
        assert self.sigma is not None
        # from the top of the switching range, in the fault's direction
        reference = self.mean + spec.direction * self.switching_span
        z = spec.direction * (block.mean - reference) / self._block_sigma(block.sensitivity)
        self.blocks += 1
        self._starts.append(block.start)
        end = block.end
        _, alarm, run, self._state = cusum(np.array([z]), self.k, self.h, self._state)
        self._emit(f"residual/{spec.name}", z, end, {"block": block.mean, "g": self._state.g, "h": self.h})
        if alarm[0] and not self.alarm:
            self.alarm = True
            self.raised += 1
            self._publish(end, 1.0, int(run[0]))
        elif alarm[0]:
            self._publish(end, 1.0, int(run[0]))  # still on: the severity so far
        elif self.alarm:
            self._clear(end)

    def _block_sigma(self, sensitivity: np.ndarray | None) -> float:
        """The healthy block's standard deviation at its operating point (see the module's notes)."""
        assert self.sigma is not None
        reference, parameter_sigma = self._reference_sensitivity, self.parameter_sigma
        if sensitivity is None or reference is None or parameter_sigma is None:
            return self.sigma
        model = parameter_sigma * (sensitivity - reference)
        return math.sqrt(self.sigma**2 + float(model @ model))

    def _publish(self, t: float, value: float, run: int) -> None:
        state = self._state
        mean_z = state.run_sum / max(run, 1)
        onset = self._starts[-run] if 0 < run <= len(self._starts) else self._starts[0]
        self._emit(
            self.spec.name,
            value,
            t,
            {
                "onset_s": onset,
                # the change: the mean since the onset, back in the residual's unit
                "severity": self.spec.direction * mean_z * (self.sigma or 0.0),
                "unit": self.spec.unit,
                # how sure the mean since the onset is above the healthy one (one-sided normal)
                "confidence": 0.5 * math.erfc(-mean_z * math.sqrt(max(run, 1)) / math.sqrt(2)),
            },
        )

    def _clear(self, t: float) -> None:
        self.alarm = False
        self._emit(self.spec.name, 0.0, t, {"unit": self.spec.unit})
