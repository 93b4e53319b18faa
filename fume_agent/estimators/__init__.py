"""Estimators in scipy.signal style: arrays in, arrays out, state passed explicitly, so the same code
runs streaming in the agent and in batch over a recording."""
