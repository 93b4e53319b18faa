"""fume-engine and fume-emulator --engine external on bad input: one line naming the option, status 2,
nothing written."""

import pytest

from emulator.cli import main as emulator_main
from emulator.engine.cli import main as engine_main


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--load-pgn", "0xFF00"], "--load-pgn: 0xff00 is not a PDU1 PGN"),
        (["--command-latency-ms", "-5"], "--command-latency-ms: -5 is outside 0..1000 ms"),
        (["--duration", "nan"], "argument --duration: nan is not a finite number"),
        (
            ["--plant", "fmu:/no/such/engine.fmu"],
            "--plant: plant spec 'fmu:/no/such/engine.fmu': no such file",
        ),
        (["--vehicle", "nonesuch"], "--vehicle:"),
    ],
)
def test_fume_engine_refuses_bad_input_in_one_line(capsys, args, says):
    assert engine_main(["run", "--bus", "virtual:bad-input", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fume-engine: error: ") and says in err


def test_fume_engine_needs_an_absorber_address_on_the_bus(capsys):
    assert engine_main(["run", "--absorber-address", "0xFF"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --absorber-address: 0xFF is not a J1939 address" in err


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--afap"], "--engine external: needs a live bus"),
        (["--engine-silence-periods", "0.5"], "--engine-silence-periods: 0.5 is outside (1, 50]"),
        (["--load-pgn", "0xFEF1"], "--load-pgn: 0xfef1 is not a PDU1 PGN"),
    ],
)
def test_the_emulator_refuses_a_bad_external_engine_setup(capsys, tmp_path, args, says):
    record = tmp_path / "run.blf"
    argv = ["run", "--engine", "external", "--no-zenoh", "--record", str(record), *args]
    assert emulator_main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err
    assert not record.exists()
