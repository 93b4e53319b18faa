"""The plant seam: the one small interface through which the emulator drives a vehicle model."""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType

import numpy as np


class Plant(ABC):
    """A vehicle model stepped in simulation time.

    Call `initialize` once before stepping (again to restart); `set_inputs` holds until the next call.
    """

    output_names: tuple[str, ...]
    """Names of the values `read` returns, in that order."""

    @property
    @abstractmethod
    def parameter_names(self) -> frozenset[str]:
        """The vehicle-profile parameters this plant takes."""

    @abstractmethod
    def initialize(self, parameters: dict[str, float], start_time: float = 0.0) -> None:
        """Apply `parameters` and (re)initialize the model state at `start_time`."""

    @abstractmethod
    def set_inputs(self, accel_pedal: float, brake_pedal: float, grade: float) -> None:
        """Pedals 0..1, grade as rise over run; held constant over the following steps."""

    @property
    def extra_input_names(self) -> frozenset[str]:
        """Inputs beyond the pedals and grade (an engine-in-the-loop coupling's torques), if any."""
        return frozenset()

    def set_input(self, name: str, value: float) -> None:
        """Set one of `extra_input_names`; held like the others until the next call."""
        raise ValueError(f"this plant has no input {name!r}")

    @abstractmethod
    def step(self, dt: float) -> None:
        """Advance the model by `dt` seconds from `time`."""

    @abstractmethod
    def read(self) -> np.ndarray:
        """Current outputs as float64, one per `output_names` entry (a fresh array)."""

    @abstractmethod
    def set_parameter(self, name: str, value: float) -> None:
        """Change a tunable parameter at run time; unknown names raise ValueError."""

    @property
    @abstractmethod
    def time(self) -> float:
        """Current simulation time, s."""

    @abstractmethod
    def close(self) -> None:
        """Release the model; the plant is unusable afterwards."""

    def read_dict(self) -> dict[str, float]:
        return dict(zip(self.output_names, self.read().tolist(), strict=True))

    def __enter__(self) -> Plant:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
