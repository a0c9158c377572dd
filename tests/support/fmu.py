"""FMUs driven through FMPy's own classes (FMU2Slave / FMU3Slave): the importer the tests
trust, not fogen's code. One Slave per FMU instance; loops of a master: replay of inputs,
the closed loop of a controller and a plant FMU (controller first in each step)."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackFreeMemoryTYPE, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE
from fmpy.fmi3 import FMU3Slave

__all__ = ["Slave", "FMICallException", "closed_loop", "replay"]

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = (ctypes.c_size_t, ctypes.c_size_t)
_libc.free.argtypes = (ctypes.c_void_p,)


class Slave:
    """One instance of the FMU at `path` (or of its extracted folder `unzip_dir`, e.g. rebuilt
    by FMPy), instantiated, with its log messages collected in `messages`."""

    def __init__(self, path: str | Path, unzip_dir: str | Path | None = None, guid: str | None = None,
                 name: str = "fmu"):
        self.md = read_model_description(str(path))
        self.fmi = 2 if self.md.fmiVersion == "2.0" else 3
        self.dir = str(unzip_dir) if unzip_dir is not None else extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.h = float(self.md.defaultExperiment.stepSize)
        self.messages: list[tuple[int, str]] = []
        cls = FMU2Slave if self.fmi == 2 else FMU3Slave
        self.fmu = cls(guid=guid or self.md.guid, unzipDirectory=self.dir,
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.fmi == 2:
            def log(env, instance, status, category, message):
                self.messages.append((int(status), message.decode()))
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = fmi2CallbackLoggerTYPE(log)
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
            self.fmu.instantiate(callbacks=self._callbacks)
        else:
            def log3(env, status, category, message):
                self.messages.append((int(status), message.decode()))
            self.fmu.instantiate(logMessage=log3)

    def start(self, start_time: float = 0.0, **parameters: float) -> None:
        """Initialization mode with `parameters` set, then step mode."""
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_time)
        if parameters:
            self.set(**parameters)
        self.fmu.exitInitializationMode()

    def set(self, **values: float) -> None:
        self.set_values(values)

    def set_values(self, values: dict[str, float]) -> None:
        refs = [self.vr[k] for k in values]
        vals = [float(v) for v in values.values()]
        (self.fmu.setReal if self.fmi == 2 else self.fmu.setFloat64)(refs, vals)

    def get(self, *names: str) -> list[float]:
        refs = [self.vr[k] for k in names]
        return list((self.fmu.getReal if self.fmi == 2 else self.fmu.getFloat64)(refs))

    def status(self) -> int:
        ref = [self.vr["status"]]
        return int((self.fmu.getInteger if self.fmi == 2 else self.fmu.getInt32)(ref)[0])

    def step(self, t: float, h: float | None = None) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=self.h if h is None else h)

    def reset(self) -> None:
        self.fmu.reset()

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def replay(ctrl: Slave, x: np.ndarray, r: np.ndarray, dr: np.ndarray | None, outputs=("u",)) -> np.ndarray:
    """Feed the controller FMU the samples x[k], r[k] (dr[k]) at t_k = k h; row k: the outputs
    after doStep(t_k, h)."""
    out = []
    names = [f"x[{i + 1}]" for i in range(x.shape[1])] + ["r"] + ([] if dr is None else ["dr"])
    for k in range(len(r)):
        values = [*x[k], r[k]] + ([] if dr is None else [dr[k]])
        ctrl.set_values(dict(zip(names, values)))
        ctrl.step(k * ctrl.h)
        out.append(ctrl.get(*outputs))
    return np.array(out)


def closed_loop(ctrl: Slave, plant: Slave, r: np.ndarray, dr: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The two FMUs for len(r) samples: at t_k the plant's x goes to the controller, the
    controller steps, its u goes to the plant, the plant steps. Returns x (at t_k, rows) and u_k."""
    n = sum(1 for name in plant.vr if name.startswith("x["))
    states = [f"x[{i + 1}]" for i in range(n)]
    xs, us = [], []
    for k in range(len(r)):
        x = plant.get(*states)
        ctrl.set_values(dict(zip(states + ["r"] + ([] if dr is None else ["dr"]),
                                 [*x, r[k]] + ([] if dr is None else [dr[k]]))))
        ctrl.step(k * ctrl.h)
        (u,) = ctrl.get("u")
        plant.set(u=u)
        plant.step(k * plant.h)
        xs.append(x)
        us.append(u)
    return np.array(xs), np.array(us)
