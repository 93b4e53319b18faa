"""A Plant over any FMI 2.0 co-simulation FMU, stepped with FMPy's low-level FMU2Slave."""

from __future__ import annotations

import ctypes
import logging
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2True,
)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription, ScalarVariable

from emulator.plant.base import Plant

PLANT_INPUTS = ("accel_pedal", "brake_pedal", "grade")
"""Plant-side input names, in the order of Plant.set_inputs."""

_log = logging.getLogger(__name__)
_LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL, logging.INFO)


def _fmu_log(env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    _log.log(
        _LEVELS[status] if 0 <= status < len(_LEVELS) else logging.ERROR,
        "%s: %s",
        instance.decode(errors="replace"),
        message.decode(errors="replace"),
    )


# FMU messages go to Python logging, not stdout. Module-level so the ctypes callbacks outlive every FMU.
_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = fmi2CallbackLoggerTYPE(_fmu_log)
_CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(ctypes.byref(_CALLBACKS))  # formats the C varargs before they reach _fmu_log


@dataclass(frozen=True)
class VariableMapping:
    """Plant-side name -> FMU variable name, so that any FMU can be bound to the plant seam."""

    inputs: dict[str, str]
    """Must map each of PLANT_INPUTS; any others are set by name with Plant.set_input."""
    outputs: dict[str, str | float]
    """Its keys, in order, become the plant's output_names; a number stands for what the model lacks."""
    parameters: dict[str, str]
    """Vehicle-profile parameters the FMU takes; others describe the vehicle to the emulator only."""

    @classmethod
    def identity(cls, model_description: ModelDescription) -> VariableMapping:
        """Same names on both sides: every Real output and parameter of the FMU, inputs by name."""
        real = [v for v in model_description.modelVariables if v.type == "Real"]
        return cls(
            inputs={v.name: v.name for v in real if v.causality == "input"},
            outputs={v.name: v.name for v in real if v.causality == "output"},
            parameters={v.name: v.name for v in real if v.causality == "parameter"},
        )


class FmuPlant(Plant):
    """Plant over an FMI 2.0 co-simulation FMU (extracted once to a temporary directory)."""

    def __init__(self, fmu_path: str | os.PathLike[str], mapping: VariableMapping | None = None) -> None:
        self._path = Path(fmu_path)
        try:
            md = read_model_description(self._path)
        except Exception as e:
            raise ValueError(f"{self._path}: not a readable FMU: {e}") from None
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise ValueError(f"{self._path}: not an FMI 2.0 co-simulation FMU")
        mapping = mapping or VariableMapping.identity(md)
        variables = {v.name: v for v in md.modelVariables}

        def bind(kind: str, table: dict[str, str], causality: str) -> dict[str, ScalarVariable]:
            bound = {}
            for plant_name, fmu_name in table.items():
                v = variables.get(fmu_name)
                if v is None or v.type != "Real" or v.causality != causality:
                    raise ValueError(
                        f"{self._path}: {kind} {plant_name!r} maps to {fmu_name!r}, "
                        f"which is not a Real {causality} of this FMU"
                    )
                bound[plant_name] = v
            return bound

        missing = [name for name in PLANT_INPUTS if name not in mapping.inputs]
        if missing:
            raise ValueError(f"{self._path}: the variable mapping lacks the input(s) {', '.join(missing)}")
        inputs = bind("input", mapping.inputs, "input")
        outputs = bind("output", {k: v for k, v in mapping.outputs.items() if isinstance(v, str)}, "output")
        constants = {k: float(v) for k, v in mapping.outputs.items() if not isinstance(v, str)}
        self._parameters = bind("parameter", mapping.parameters, "parameter")
        self._extra_inputs = {name: v for name, v in inputs.items() if name not in PLANT_INPUTS}

        # Pre-resolved ctypes arrays: the per-step calls then allocate nothing.
        self._in_vr = (ctypes.c_uint * 3)(*(inputs[name].valueReference for name in PLANT_INPUTS))
        self._in_val = (ctypes.c_double * 3)()
        # Variables first, then constants: one getReal fills the front of the output array.
        self.output_names = (*outputs, *constants)
        self._n_out = len(outputs)
        self._out_vr = (ctypes.c_uint * self._n_out)(*(v.valueReference for v in outputs.values()))
        self._out = np.zeros(len(self.output_names))
        self._out[self._n_out :] = list(constants.values())
        self._out_c = np.ctypeslib.as_ctypes(self._out)
        self._par_vr = (ctypes.c_uint * 1)()
        self._par_val = (ctypes.c_double * 1)()

        self._unzipdir = extract(self._path)
        self._slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self._unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=self._path.stem,
        )
        self._slave.instantiate(callbacks=_CALLBACKS)
        self._component = self._slave.component
        self._time = 0.0
        self._initialized = False
        self._closed = False

    @property
    def parameter_names(self) -> frozenset[str]:
        return frozenset(self._parameters)

    @property
    def time(self) -> float:
        return self._time

    def initialize(self, parameters: dict[str, float], start_time: float = 0.0) -> None:
        """Parameters not given keep the FMU's start values (also after a previous initialize)."""
        if self._initialized:
            self._slave.reset()
        for name, value in parameters.items():
            self.set_parameter(name, value)
        self._slave.setupExperiment(startTime=start_time)
        self._slave.enterInitializationMode()
        # inputs held from before a restart apply to the initial state too
        self._slave.fmi2SetReal(self._component, self._in_vr, 3, self._in_val)
        self._slave.exitInitializationMode()
        self._time = start_time
        self._initialized = True

    def set_inputs(self, accel_pedal: float, brake_pedal: float, grade: float) -> None:
        val = self._in_val
        val[0] = accel_pedal
        val[1] = brake_pedal
        val[2] = grade
        self._slave.fmi2SetReal(self._component, self._in_vr, 3, val)

    @property
    def extra_input_names(self) -> frozenset[str]:
        return frozenset(self._extra_inputs)

    def set_input(self, name: str, value: float) -> None:
        v = self._extra_inputs.get(name)
        if v is None:
            raise ValueError(f"FMU {self._path} has no input {name!r}")
        self._par_vr[0] = v.valueReference
        self._par_val[0] = value
        self._slave.fmi2SetReal(self._component, self._par_vr, 1, self._par_val)

    def step(self, dt: float) -> None:
        if not self._initialized:
            raise RuntimeError(f"{self._path.name}: initialize() the plant before stepping it")
        self._slave.fmi2DoStep(self._component, self._time, dt, fmi2True)
        self._time += dt

    def read(self) -> np.ndarray:
        self._slave.fmi2GetReal(self._component, self._out_vr, self._n_out, self._out_c)
        return self._out.copy()

    def set_parameter(self, name: str, value: float) -> None:
        v = self._parameters.get(name)
        if v is None:
            raise ValueError(f"unknown parameter {name!r} for FMU {self._path}")
        value = float(value)
        lo = -math.inf if v.min is None else float(v.min)
        hi = math.inf if v.max is None else float(v.max)
        if not lo <= value <= hi:  # also rejects NaN
            raise ValueError(f"parameter {name} = {value:g} is outside [{lo:g}, {hi:g}] (FMU {self._path})")
        self._par_vr[0] = v.valueReference
        self._par_val[0] = value
        try:
            self._slave.fmi2SetReal(self._component, self._par_vr, 1, self._par_val)
        except FMICallException as e:
            raise ValueError(f"FMU {self._path} rejected parameter {name} = {value:g}: {e}") from None

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._initialized:
            self._slave.terminate()
        self._slave.freeInstance()
        shutil.rmtree(self._unzipdir, ignore_errors=True)
