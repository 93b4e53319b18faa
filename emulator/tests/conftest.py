"""Shared test data: a plausible vehicle state, as the emulator's plant and accumulators produce it."""

import pytest

TRUCK_STATE = {
    "accel_pedal": 0.3,
    "brake_pedal": 0.0,
    "driver_demand_pct": 40.0,
    "indicated_torque_pct": 35.0,
    "engine_speed_rpm": 1500.0,
    "max_available_pct": 95.0,
    "friction_torque_pct": 7.0,
    "speed_mps": 15.0,
    "lockup_engaged": 1.0,
    "shift_in_progress": 0.0,
    "wheel_radius_m": 0.565,
    "final_drive": 9.06,
    "gear": 5.0,
    "gear_ratio": 1.0,
    "fuel_rate_lph": 25.0,
    "fuel_used_l": 1.0,
    "distance_m": 3000.0,
    "accel_mps2": 0.1,
    "grade": 0.01,
    "idle_rpm": 700.0,
    "governed_rpm": 2600.0,
    "ref_torque_nm": 1108.0,
    "coolant_temp_c": 88.0,
    "oil_temp_c": 95.0,
    "oil_pressure_kpa": 320.0,
    "ambient_temp_c": 20.0,
    "engine_hours": 2150.0,
    "engine_revolutions": 1.8e8,
    "odometer_km": 48_213.0,
    "total_fuel_l": 41_870.0,
    "mass_kg": 9478.0,
    **{f"wot_rpm_{k}": 700.0 + 300 * k for k in range(1, 7)},
    **{f"wot_nm_{k}": 600.0 + 50 * k for k in range(1, 7)},
}


@pytest.fixture
def truck_state() -> dict[str, float]:
    return dict(TRUCK_STATE)
