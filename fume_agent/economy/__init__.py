"""Fuel-economy guidance from the learned vehicle: a fuel map fitted on the bus, the pipeline's road
load, advisors with their estimated savings, and a trip summary against the model's best."""
