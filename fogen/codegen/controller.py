"""The emitted controller as a Python object: `<name>_init` / `<name>_step` of one build,
compiled for this host and bound from its manifest (fogen.codegen.binding).

    ctrl = fogen.build(spec).controller()
    u = ctrl.step(t, x, r, dr)

Sizes, signatures, status codes and the estimate layout all come from the manifest.
"""

from __future__ import annotations

import ctypes
import re
import threading
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from fogen.core.errors import FogenError

if TYPE_CHECKING:
    from fogen.codegen.manifest import Manifest
    from fogen.codegen.pipeline import Build


#: manifest function names that read the controller's estimates (C accessor), first match wins
ESTIMATE_ACCESSORS = ("estimates", "get_estimates", "read_estimates", "ctrl_estimates")


class ControllerStepError(RuntimeError):
    """The C step refused a sample (an ERR_* status; fogen.codegen.signatures.refused): u is the
    held last u, the estimates are unchanged."""

    def __init__(self, name: str, status: str, code: int, t: float, u: float):
        self.status, self.code, self.t, self.u = status, code, t, u
        super().__init__(f"{name}_step at t = {t:.6g}: {status} ({code}); u held at {u:.6g}")


def scalar_groups(manifest: Manifest) -> set[str]:
    """The groups that are one estimate by nature (D: its slot name is not indexed)."""
    names = {slot.name for slot in manifest.estimates}
    return {key for key, idx in estimate_groups(manifest).items() if len(idx) == 1 and key in names}


def estimate_groups(manifest: Manifest) -> dict[str, list[int]]:
    """theta_v1_1, theta_v1_2 -> theta_v1; rho1, rho2 -> rho; D -> D (indices in layout order)."""
    groups: dict[str, list[int]] = {}
    for slot in sorted(manifest.estimates, key=lambda s: s.index):
        if re.search(r"_\d+$", slot.name):
            key = re.sub(r"_\d+$", "", slot.name)
        elif re.fullmatch(r"[A-Za-z]+\d+", slot.name):
            key = re.sub(r"\d+$", "", slot.name)
        else:
            key = slot.name
        groups.setdefault(key, []).append(slot.index)
    return groups


class Controller:
    """The emitted controller object `<name>_ctrl` with `<name>_init` / `<name>_step`.

    step(t, x, r, dr) -> u takes one sample (t: time since init, x: the measured
    state, n values, r and dr = D^alpha r at t) and returns the control to hold until
    the next sample. `status` is the name of the last status code ("OK",
    "BEYOND_HORIZON": taken; "ERR_INPUT", "ERR_GAIN", "ERR_NONFINITE": refused; see the
    manifest). A refused sample raises ControllerStepError (with raise_on_error=False
    it returns the held u instead and only sets `status`). Sizes, signatures and codes
    come from the manifest; an array of another length or shape is a ValueError.

    Threads: every call holds the instance's lock, so threads sharing one Controller
    take turns (each call sees its own x and gets its own u; `status` is the last
    call's, of whichever thread). The C itself is re-entrant per instance, not
    shareable: one <name>_ctrl per thread runs in parallel, one shared needs a lock."""

    def __init__(self, build: Build, est0=None, raise_on_error: bool = True):
        from fogen.codegen.signatures import refused

        manifest = build.manifest
        if manifest is None or not manifest.has("step"):
            raise FogenError(f"{build.name}: no controller step was emitted (the spec gives no sampling "
                             "period: set integrator.h or simulation.h)")
        self.build = build
        self.manifest = manifest
        self.name = manifest.name
        self.h = float(manifest.h)
        self.raise_on_error = raise_on_error
        self._lib = build.library()
        self._struct = self._lib.struct("ctrl")
        self._codes = {v: k for k, v in manifest.status.items()}
        self._taken = {v for k, v in manifest.status.items() if not refused(k)}    # OK, BEYOND_HORIZON
        self._x = np.zeros(manifest.sizes["NX"], dtype=self._lib.dtype)
        self._u = np.zeros(1, dtype=self._lib.dtype)
        self._accessor = next((a for a in ESTIMATE_ACCESSORS if manifest.has(a)), None)
        self._groups = estimate_groups(manifest)
        self._lock = threading.RLock()         # one call at a time on the struct and the buffers
        self._scalars = scalar_groups(manifest)
        self.status = "OK"
        self.reset(est0)

    def __repr__(self) -> str:
        gains = f", {len(self.gain_names)} runtime gains" if self.manifest.gains else ""
        return (f"<fogen.Controller {self.name}: n = {self.n}, {self.n_est} estimates, h = {self.h:g}, "
                f"{self.manifest.precision}{gains}, status {self.status}>")

    @property
    def n(self) -> int:
        return self.manifest.sizes["NX"]

    @property
    def n_est(self) -> int:
        return self.manifest.sizes["NEST"]

    def default_est0(self) -> np.ndarray:
        """The spec's initial estimates (simulation section), else zeros."""
        sim = self.build.model.simulation
        if sim is not None:
            return np.array([float(v) for v in sim.est0])
        return np.zeros(self.n_est)

    def reset(self, est0=None) -> None:
        """`<name>_init` again: estimates est0 (NEST values in the manifest's layout;
        default default_est0()), the history emptied, the next sample is sample 0. In a
        runtime-gain build init loads the default gains: set_gains again after a reset."""
        values = self.default_est0() if est0 is None else self._vector(est0, self.n_est, "est0", "NEST")
        with self._lock:
            code = int(self._lib.init(self._struct, self.h, self._lib.as_array(values)))
            self.status = self._codes.get(code, str(code))
        if code != 0:
            raise FogenError(f"{self.name}_init failed: {self.status} ({code})")

    @property
    def gain_names(self) -> list[str]:
        """The runtime gains' names in the layout <NAME>_GAIN_* (empty: constant gains)."""
        return [g.name for g in sorted(self.manifest.gains, key=lambda g: g.index)]

    def default_gains(self) -> dict[str, float]:
        """name -> default value (<name>_gains_default); a runtime-gain build only."""
        self._need_gains()
        g = np.zeros(self.manifest.sizes["NGAINS"], dtype=self._lib.dtype)
        with self._lock:
            self._lib.gains_default(g)
        return {name: float(v) for name, v in zip(self.gain_names, g)}

    @property
    def gains(self) -> dict[str, float]:
        """name -> the value in use (<name>_get_gains)."""
        self._need_gains()
        g = np.zeros(self.manifest.sizes["NGAINS"], dtype=self._lib.dtype)
        with self._lock:
            self._lib.get_gains(self._struct, g)
        return {name: float(v) for name, v in zip(self.gain_names, g)}

    def set_gains(self, gains) -> None:
        """<name>_set_gains: a mapping name -> value (the others keep their value in use) or the
        whole vector in the layout <NAME>_GAIN_*. Raises FogenError when the C refuses them
        (ERR_GAINS: not finite, not > 0, or a Gamma_i not symmetric positive definite); the
        gains in use are then unchanged. A Gamma_i entry given by name sets its mirror too."""
        self._need_gains()
        with self._lock:                         # the gains in use read and replaced in one go
            if isinstance(gains, Mapping):
                in_use = self.gains
                vector = self.manifest.gain_vector(dict(gains), base=[in_use[n] for n in self.gain_names])
            else:
                vector = self._vector(gains, len(self.gain_names), "the gain vector", "NGAINS")
            code = int(self._lib.set_gains(self._struct, self._lib.as_array(vector)))
        if code != 0:
            raise FogenError(f"{self.name}_set_gains refused the gains: {self._codes.get(code, code)} "
                             "(a gain not finite or not > 0, or a Gamma_i not symmetric positive definite); "
                             "the gains in use are unchanged")

    def _need_gains(self) -> None:
        if not self.manifest.gains:
            raise FogenError(f"{self.name}: this build has constant gains (build with runtime_gains=True)")

    def _vector(self, values, size: int, what: str, macro: str) -> np.ndarray:
        """values as exactly `size` floats: a 1-D sequence of that length (a scalar when size is 1).
        Anything else is a ValueError naming the size (numpy would broadcast a scalar or a
        1-element list over every entry)."""
        try:
            array = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{self.name}: {what} must be {size} real numbers ({macro} = {size}): {exc}") from None
        if array.ndim == 0 and size == 1:
            array = array.reshape(1)
        if array.shape != (size,):
            raise ValueError(f"{self.name}: {what} must be a 1-D sequence of {macro} = {size} values, "
                             f"got shape {array.shape}")
        return array

    def step(self, t: float, x, r: float = 0.0, dr: float = 0.0) -> float:
        """One sample of `<name>_step`; returns u. x: the n = NX state values (1-D)."""
        values = self._vector(x, self.n, "x", "n")
        with self._lock:
            self._x[:] = values
            code = int(self._lib.step(self._struct, float(t), self._x, float(r), float(dr), self._u))
            self.status = status = self._codes.get(code, str(code))
            u = float(self._u[0])
        if self.raise_on_error and code not in self._taken:
            raise ControllerStepError(self.name, status, code, float(t), u)
        return u

    def save(self) -> bytes:
        """A snapshot of the whole controller (the raw `<name>_ctrl` memory: integrator
        history, estimates, last u); restore() returns to it. Valid for this build on this
        machine only. With save/restore the controller is a pure function of (state, input),
        as a discrete-time system library expects (see tests/test_python_control.py)."""
        with self._lock:
            return bytes(self._struct)

    def restore(self, snapshot: bytes) -> None:
        """Continue from a save() of this build."""
        if len(snapshot) != len(self._struct):
            raise ValueError(f"{self.name}: a snapshot has {len(self._struct)} bytes, got {len(snapshot)}")
        with self._lock:
            ctypes.memmove(self._struct, snapshot, len(self._struct))

    @property
    def estimates(self) -> dict[str, np.ndarray | float]:
        """The estimates at the last accepted sample, by group of the manifest's layout:
        theta_v1, theta_v2, ... (q_i values each), rho (n - 1 values), D (a float). The same
        shapes as Result.estimates without its leading axis of nodes."""
        flat = self.estimate_vector()
        return {key: float(flat[idx[0]]) if key in self._scalars else flat[idx].copy()
                for key, idx in self._groups.items()}

    def estimate_vector(self) -> np.ndarray:
        """All NEST estimates in the manifest's layout (through the C accessor)."""
        if self._accessor is None:
            # TODO(lead): the C rewrite adds an accessor of the controller's estimates; once
            # signatures.py declares it, add its name to ESTIMATE_ACCESSORS if it is not there.
            raise NotImplementedError(
                f"{self.name}: this build has no C accessor for the controller's estimates "
                f"(none of {', '.join(ESTIMATE_ACCESSORS)} in the manifest); the emitted C of this "
                "fogen version keeps them private to <name>_ctrl")
        out = np.zeros(self.n_est, dtype=self._lib.dtype)
        with self._lock:
            getattr(self._lib, self._accessor)(self._struct, out)
        return out.astype(float)
