"""Health monitoring: model-based residuals with change detectors, and the ECUs' DM1 trouble codes."""

from fume_agent.health.monitor import WANTED_GROUPS, HealthConfig, HealthMonitor, merge_wanted

__all__ = ["WANTED_GROUPS", "HealthConfig", "HealthMonitor", "merge_wanted"]
