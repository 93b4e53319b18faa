"""The ideal world the accuracy floors set before issue 19 were measured in, for tests and benchmarks that
still hold them: the truck exactly as its vehicle profile says (``fume-emulator --realism ideal``), and an
agent installed by someone who knew that profile exactly, an *oracle* installation written from the
emulator's vehicle file.

That knowledge is the test bench's, never the agent's: the agent ships spec-sheet installations
(``fume_agent/installations_data``) and reads an oracle only when a harness hands it one with
``--installation``. In every other world (``typical``, ``harsh``) the agent runs on its shipped
installation, as it would in a truck.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from emulator.vehicles import load_vehicle
from fume_agent.installations import free_radius_m

IDEAL = "ideal"
# Sizes the oracle's radius is expressed in: the installation format takes a tyre designation and a
# rolling factor; the one whose factor for the plant's radius is nearest a radial tyre's 0.97 is used.
TYRES = ("395/85R20", "295/75R22.5")
WHEELS = 2  # the plant's wheel inertia is the vehicle's total: split over two positions


def _crr_sigma(crr: float) -> float:
    """As the installations before issue 19 had it: a military tyre's C_rr known to ±20 %, a low-rolling
    on-road tyre's (SmartWay, C_rr below 0.008) to ±8 %."""
    return crr * (0.2 if crr >= 0.008 else 0.082)


def _text(vehicle_id: str) -> str:
    profile = load_vehicle(vehicle_id)
    p = profile.plant_parameters
    radius = p["wheel_radius_m"]
    tyre = min(TYRES, key=lambda size: abs(radius / free_radius_m(size) - 0.97))
    factor = radius / free_radius_m(tyre)
    crr, sigma = p["crr"], _crr_sigma(p["crr"])
    oracle = f"the emulator's {vehicle_id} vehicle profile (tools/ideal_world.py: an oracle, no spec sheet)"
    return "\n".join(
        (
            f"# Oracle installation: {oracle}.",
            f'vehicle = "{vehicle_id}"',
            f'description = "{profile.name}, as its vehicle profile says exactly"',
            "[tyre]",
            f'designation = "{tyre}"',
            f'source = "{oracle}"',
            f"wheels = {WHEELS}",
            f'rolling_radius_factor = {{ value = {factor!r}, sigma = 0.0, source = "{oracle}" }}',
            f"wheel_inertia_kgm2 = {{ value = {p['wheel_inertia_kgm2'] / WHEELS!r}, sigma = 0.0, "
            f'source = "{oracle}" }}',
            "[driveline]",
            'class = "the plant\'s"',
            f'efficiency = {{ value = {p["driveline_efficiency"]!r}, sigma = 0.0, source = "{oracle}" }}',
            "[rolling_resistance]",
            f"crr = {{ value = {crr!r}, low = {crr - sigma!r}, high = {crr + sigma!r}, "
            f'source = "{oracle}" }}',
            "[mass]",
            f'curb_kg = {{ value = {profile.curb_mass_kg!r}, sigma = 0.0, source = "{oracle}" }}',
            f'payload_kg = {{ value = {profile.payload_max_kg!r}, sigma = 0.0, source = "{oracle}" }}',
            "",
        )
    )


def oracle_installation(vehicle_id: str, folder: Path | None = None) -> Path:
    """The oracle installation of a vehicle profile, as a file for ``fume-agent --installation``, in
    ``folder`` (default: one of this user's in the temporary directory)."""
    folder = folder or Path(tempfile.gettempdir()) / f"fume-hil-oracle-{os.getuid()}"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{vehicle_id}.oracle.toml"
    text = _text(vehicle_id)
    if not path.is_file() or path.read_text() != text:
        # Concurrent harnesses may write it at once: each its own temporary file, renamed into place.
        with tempfile.NamedTemporaryFile("w", dir=folder, suffix=".toml", delete=False) as stream:
            stream.write(text)
        os.replace(stream.name, path)
    return path


def agent_installation_args(vehicle_id: str, realism: str, folder: Path | None = None) -> list[str]:
    """The agent's options for a run in ``realism``'s world: the oracle (written into ``folder``) in the
    ideal one, else none (the shipped spec-sheet installation)."""
    if realism != IDEAL:
        return []
    return ["--installation", str(oracle_installation(vehicle_id, folder))]
