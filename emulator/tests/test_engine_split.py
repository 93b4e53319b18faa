"""A bus profile cut for the engine bench: every group sent by exactly one side, the pedal from the cab."""

import pytest

from bus_profiles import load_bus_profile
from emulator.ecus import build_groups
from emulator.engine.split import CAB, engine_side, vehicle_side
from fume_hil.errors import InputError


@pytest.mark.parametrize("name", ["lmtv", "mrap", "class8", "lmtv_legacy"])
def test_each_group_goes_out_from_one_side_only(name):
    profile = load_bus_profile(name)
    engine, vehicle = engine_side(profile), vehicle_side(profile)
    assert set(engine.ecus) == {"engine"}
    assert "engine" not in vehicle.ecus and {"cab", "bench"} <= set(vehicle.ecus)
    # Every group of the truck is on the bench bus once, EEC2 twice: the engine's and the cab's pedal.
    assert set(engine.messages) | set(vehicle.messages) == set(profile.messages)
    assert set(engine.messages) & set(vehicle.messages) == {"EEC2"}
    assert vehicle.messages["CCVS1"].ecu == "cluster"
    assert {"EEC1", "EEC3", "EC1", "LFE1", "ET1"} <= set(engine.messages)
    addresses = [ecu.address for ecu in vehicle.ecus.values()] + [profile.ecus["engine"].address]
    assert len(addresses) == len(set(addresses))


def test_the_cab_sends_only_the_pedal_in_eec2():
    vehicle = vehicle_side(load_bus_profile("lmtv"))
    (eec2,) = [group for group in build_groups(vehicle) if group.name == "EEC2"]
    assert eec2.source_address == CAB.address
    state = {"accel_pedal": 0.42, "brake_pedal": 0.0, "grade": 0.0}
    raws = eec2.encoder.raw_values(state, None)
    assert raws["AccelPedalPosition1"] == round(42 / 0.4)
    assert raws["AccelPedal1LowIdleSwitch"] == 0
    assert raws["EnginePctLoadAtCurrentSpeed"] == 0xFF  # the cab does not know the engine's load
    assert raws["ActualMaxAvailableEnginePctTorque"] == 0xFF


def test_a_profile_without_an_engine_cannot_go_on_the_bench():
    profile = load_bus_profile("lmtv")
    no_engine = type(profile)(profile.source, profile.bitrate, {}, {})
    with pytest.raises(InputError, match="no 'engine' ECU"):
        engine_side(no_engine)
