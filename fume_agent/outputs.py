"""Where the agent's estimates, advice, health samples and security reports go: zenoh, JSON Lines files
and Rerun, each through one sink."""

from __future__ import annotations

import sys
from dataclasses import replace
from typing import Any

from fume_agent.economy.advisors import Advice
from fume_agent.economy.monitor import TripSummary
from fume_agent.security import SecurityReport
from fume_agent.shared_types import Estimate
from fume_agent.sources import DEGRADED_SHARE, SourceWatch
from fume_hil.streams import StreamPublisher
from fume_hil.viz import RerunLog

# While frames are missing (over DEGRADED_SHARE of the schedule), each published interval's half-widths
# grow by this much per unit of the missing share, up to MAX_WIDENING: 5 % missing, 1.5 times as wide. A
# rule, not a model: the filters' own covariances assume every scheduled frame arrived on time.
WIDENING_PER_SHARE = 10.0
MAX_WIDENING = 3.0


class EstimateSink:
    """Estimates to zenoh, JSON Lines and Rerun. ``watch`` (set by the agent): the bus's frames missing
    by schedule; while it is degraded, each estimate says so (``degraded``, ``missing_share``) and its
    interval is widened."""

    def __init__(self, publisher: StreamPublisher, rerun: RerunLog) -> None:
        self.publisher = publisher
        self.rerun = rerun
        self.latest: dict[str, Estimate] = {}
        self.watch: SourceWatch | None = None

    def __call__(self, estimate: Estimate) -> None:
        extra: dict[str, object] = {"t_ref": estimate.t_ref}
        share = 0.0 if self.watch is None else self.watch.loss_share
        if share > DEGRADED_SHARE:
            extra["degraded"], extra["missing_share"] = True, round(share, 4)
            if estimate.ci95 is not None:
                estimate = replace(estimate, ci95=_widened(estimate.value, estimate.ci95, share))
        if estimate.ci95 is not None:
            extra["ci95"] = list(estimate.ci95)
        self.publisher.publish(estimate.name, estimate.value, estimate.t_sim, **extra)
        entity = f"estimate/{estimate.name}"
        self.rerun.scalar(entity, estimate.t_ref, estimate.value)
        if estimate.ci95 is not None:  # the band as two series: the dashboard draws them beside the value
            self.rerun.scalar(f"{entity}/ci95/low", estimate.t_ref, estimate.ci95[0])
            self.rerun.scalar(f"{entity}/ci95/high", estimate.t_ref, estimate.ci95[1])
        self.latest[estimate.name] = estimate

    def close(self, complete: bool = True) -> None:
        self.publisher.close(complete)
        self.rerun.flush()


def _widened(value: float, ci95: tuple[float, float], share: float) -> tuple[float, float]:
    factor = min(MAX_WIDENING, 1.0 + WIDENING_PER_SHARE * share)
    low, high = ci95
    return value - factor * (value - low), value + factor * (high - value)


class AdviceSink:
    """Advice on ``fume/<vehicle>/advice`` (the sample's name is the advice's kind, its value the
    estimated saving in percent), into a JSON Lines file, into Rerun, and on stderr unless quiet."""

    def __init__(self, publisher: StreamPublisher, rerun: RerunLog, quiet: bool) -> None:
        self.publisher = publisher
        self.rerun = rerun
        self.quiet = quiet
        self.count = 0

    def __call__(self, advice: Advice) -> None:
        self.publisher.publish(advice.kind, advice.saving_pct, advice.t, **advice.fields())
        self.rerun.scalar(f"advice/{advice.kind}", advice.t, advice.saving_pct)
        self.count += 1
        if not self.quiet:
            print(f"advice: {advice.kind}: {advice.message}", file=sys.stderr)

    def summary(self, trip: TripSummary, t_sim: float) -> None:
        """The trip summary, as the last advice sample (name ``trip_summary``)."""
        self.publisher.publish(
            "trip_summary",
            trip.potential_pct,
            t_sim,
            message=trip.describe(),
            distance_km=round(trip.distance_km, 4),
            fuel_l=round(trip.fuel_l, 4),
            l_per_100km=round(trip.per_100km(trip.fuel_l), 3),
            modelled_l_per_100km=round(trip.per_100km(trip.modelled_l), 3),
            best_l_per_100km=round(trip.per_100km(trip.best_l), 3),
            savings_l={kind: round(litres, 4) for kind, litres in trip.savings_l.items()},
        )

    def close(self, complete: bool = True) -> None:
        self.publisher.close(complete)


class HealthSink:
    """Alarms, residuals, trouble codes and lamps, as ``health/<name>`` samples; in Rerun each residual's
    CUSUM evidence beside it as ``health/cusum/<name>``, with the threshold it alarms at."""

    def __init__(self, publisher: StreamPublisher, rerun: RerunLog) -> None:
        self.publisher = publisher
        self.rerun = rerun

    def __call__(self, name: str, value: float, t_sim: float, extra: dict[str, Any]) -> None:
        self.publisher.publish(name, value, t_sim, **extra)
        t = extra.get("t_ref", t_sim)
        self.rerun.scalar(f"health/{name}", t, value)
        channel = name.removeprefix("residual/")
        if channel != name:
            self.rerun.scalar(f"health/cusum/{channel}", t, extra["g"])
            self.rerun.scalar(f"health/cusum/{channel}/threshold", t, extra["h"])

    def close(self, complete: bool = True) -> None:
        self.publisher.close(complete)


class SecuritySink:
    """Suspicious traffic on ``fume/<vehicle>/security`` (the sample's name is the report's kind, its value
    the address, the rest its fields: NAMEs, group ...), into a JSON Lines file, into Rerun as
    ``security/<kind>/<address>`` (1 at each report), and on stderr unless quiet."""

    def __init__(self, publisher: StreamPublisher, rerun: RerunLog, quiet: bool) -> None:
        self.publisher = publisher
        self.rerun = rerun
        self.quiet = quiet

    def __call__(self, report: SecurityReport) -> None:
        self.publisher.publish(report.kind, float(report.address), report.t, **report.fields())
        self.rerun.scalar(f"security/{report.kind}/{report.address:02x}", report.t, 1.0)
        if not self.quiet:
            print(f"security: {report.describe()}", file=sys.stderr)

    def close(self, complete: bool = True) -> None:
        self.publisher.close(complete)
