"""Stage 1: YAML plant spec -> validated PlantSpec.

The spec is untrusted data. Expressions go through the whitelist parser in
`fogen.frontend.expr` (Python `ast`, closed namespace); nothing is eval'd or
sympify'd. Numbers are kept exact (sympy Rational from their decimal text).
Every error is a SpecError naming file, key and YAML line.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import os
import re
import stat
from collections.abc import Mapping
from typing import Any

import sympy as sp

from fogen.core.errors import SpecError, echo
from fogen.frontend.reader import _Reader
from fogen.frontend.schema import (  # the stage's types and limits, re-exported
    AUTO_LAYER_DIGITS,
    CHAIN_RULES,
    DEFAULT_HORIZON_STEPS,
    DEFAULT_INTEGRATOR_TOL,
    LAYER_RULES,
    LEAKAGE_KINDS,
    MAX_HORIZON_STEPS,
    MAX_SIMULATION_STEPS,
    PRECISIONS,
    PRESETS,
    ROBUST_TERMS,
    SOE_MODE_ESTIMATE_MAX,
    TOL_MIN,
    DesignSpec,
    InitialEstimates,
    IntegratorSpec,
    LeakageSpec,
    PlantSpec,
    SimulationSpec,
    _MAX_SPEC_CHARS,
    _TOP_KEYS,
    integrator_design_problem,
    max_horizon_steps,
)
from fogen.frontend.yaml_tree import TAG, Scalar, Tree, canonical_json, compose

__all__ = ["AUTO_LAYER_DIGITS", "CHAIN_RULES", "DEFAULT_HORIZON_STEPS", "DEFAULT_INTEGRATOR_TOL", "LAYER_RULES",
           "LEAKAGE_KINDS", "MAX_HORIZON_STEPS", "MAX_SIMULATION_STEPS", "PRECISIONS", "PRESETS", "ROBUST_TERMS",
           "SOE_MODE_ESTIMATE_MAX", "TOL_MIN", "DesignSpec", "InitialEstimates", "IntegratorSpec", "LeakageSpec",
           "PlantSpec", "SimulationSpec", "integrator_design_problem", "max_horizon_steps", "load_spec",
           "parse_spec", "read_text_file", "with_overrides", "simulation_overrides", "located_error"]


def load_spec(path: str | os.PathLike[str]) -> PlantSpec:
    """Read and validate a spec file. Raises SpecError (one line) on bad input,
    including a missing or unreadable file and text that is not UTF-8."""
    source = os.fspath(path)
    return parse_spec(read_text_file(source, "spec"), source=source)


def read_text_file(source: str, what: str, max_chars: int = _MAX_SPEC_CHARS) -> str:
    """The UTF-8 text of a file the user names (a spec, a sweep or space file): a regular file
    (a FIFO would block the open or the read forever, a device such as /dev/zero never
    ends), read with a bound. SpecError (one line) when it cannot be read, is not a regular
    file, is larger than 4 max_chars bytes or is not UTF-8. `what` names it in the messages."""
    try:
        # O_NONBLOCK: opening a FIFO without a writer returns at once, and fstat then refuses it
        fd = os.open(source, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as fh:
            kind = _file_kind(os.fstat(fh.fileno()).st_mode)
            if kind:
                raise SpecError(source, "", f"cannot read {what} file: it is {kind}, not a regular file")
            raw = fh.read(4 * max_chars + 1)
    except (OSError, ValueError) as exc:     # ValueError: a NUL in the path
        raise SpecError(source, "", f"cannot read {what} file: {getattr(exc, 'strerror', None) or exc}") from None
    if len(raw) > 4 * max_chars:
        raise SpecError(source, "", f"{what} is too large (more than {4 * max_chars} bytes)")
    try:
        return raw.decode("utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        message = f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        raise SpecError(source, "", message, line) from None


def _file_kind(mode: int) -> str | None:
    """None for a regular file, else what it is."""
    if stat.S_ISREG(mode):
        return None
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
    return next((text for test, text in kinds if test(mode)), "not a regular file")


def parse_spec(text: str, source: str = "<string>") -> PlantSpec:
    """Validate spec text and return the PlantSpec. Raises SpecError on bad input."""
    if len(text) > _MAX_SPEC_CHARS:
        raise SpecError(source, "", f"spec is too large ({len(text)} characters; at most {_MAX_SPEC_CHARS})")
    root = compose(text, source)
    if root is None:
        raise SpecError(source, "", "spec is empty: expected a mapping with keys " + ", ".join(_TOP_KEYS), 1)
    tree = Tree(source)
    data = tree.plain(root, "", 0)
    return _validate(data, source, tree.lines, root.start_mark.line + 1)


def _validate(data: Any, source: str, lines: dict[str, int], root_line: int,
              overridden: Mapping[str, str] | None = None) -> PlantSpec:
    digest = hashlib.sha256(canonical_json(data).encode("utf-8")).hexdigest()
    spec = _Reader(source, lines, root_line, overridden).plant(data, digest)
    # data is the caller's own (a fresh tree, or with_overrides' copy) and the reader only reads it
    return dataclasses.replace(spec, tree=data, overridden=dict(overridden or {}))


def located_error(spec: PlantSpec, path: str, message: str, at: str | None = None) -> SpecError:
    """The SpecError the reader raises for the key `path` of this spec (at `at`, default the key):
    its YAML line, or the override its value came from. For the rules that run after reading
    (fogen.design.modifications)."""
    from fogen.frontend.reader_base import _ReaderBase

    return _ReaderBase(spec.source, dict(spec.lines), 1, spec.overridden).error(path, message, at)


def with_overrides(spec: PlantSpec, overrides: Mapping[str, Any], origin: str = "override",
                   labels: Mapping[str, str] | None = None) -> PlantSpec:
    """The spec with values replaced at dotted paths ("design.a", "simulation.x0[1]",
    "integrator.h"), validated again as a whole by the same reader as the file: an
    override gets the checks and the messages a value in the YAML gets. Values are
    numbers (sympy Rationals stay exact), strings (number text such as "1e-3" or
    "1/100" is read exactly, expressions, names) or lists of them. A message about
    an overridden value names its origin instead of a YAML line: labels[path]
    (e.g. "option --t-end"), else `origin`. The spec hash is that of the new content."""
    if spec.tree is None:
        raise ValueError("with_overrides needs a spec read from YAML text (load_spec / parse_spec)")
    data = copy.deepcopy(spec.tree)
    lines = dict(spec.lines)
    labels = dict(labels or {})
    for path, value in overrides.items():
        _set_path(data, path, _as_tree(value), spec.source)
    overridden = {**spec.overridden, **{path: labels.get(path, origin) for path in overrides}}
    return _validate(data, spec.source, lines, 1, overridden)


def simulation_overrides(spec: PlantSpec, *, t_end=None, h=None, robust: str | None = None, noise=None,
                         noise_seed=None, extra: Mapping[str, Any] | None = None,
                         labels: Mapping[str, str] | None = None) -> PlantSpec:
    """The spec a joint closed-loop simulation runs: the given simulation overrides,
    and the controller's integrator built for the simulation step (its tables are
    designed for one h) with a design horizon covering t_end. The one rule for the
    CLI and the study. noise: simulation.noise.std (a number for every state, or a list),
    or a mapping of simulation.noise's keys; noise_seed: simulation.noise.seed. The design
    rules that read the noise (docs/method.md#measurement-noise) see the new value.
    labels: how messages name each override's origin (with_overrides)."""
    if spec.simulation is None:
        raise SpecError(spec.source, "simulation", "no `simulation` section: a simulation needs theta, x0, t_end and h",
                        spec.lines.get("name"))
    overrides: dict[str, Any] = dict(extra or {})
    if t_end is not None:
        overrides["simulation.t_end"] = t_end
    if h is not None:                  # one period: a spec's integrator.h moves with the step
        overrides["simulation.h"] = h
        if isinstance(spec.tree, dict) and isinstance(spec.tree.get("integrator"), dict) \
                and "h" in spec.tree["integrator"]:
            overrides["integrator.h"] = h
    if robust is not None:
        overrides["design.robust"] = robust
    if isinstance(noise, Mapping):
        overrides.update({f"simulation.noise.{key}": value for key, value in noise.items()})
    elif noise is not None:
        overrides["simulation.noise.std"] = noise
    if noise_seed is not None:
        overrides["simulation.noise.seed"] = noise_seed
    staged = with_overrides(spec, overrides, "option", labels) if overrides else spec
    sim = staged.simulation
    # the horizon is in seconds: what the spec gives (or its default), at least t_end
    final = {"integrator.h": sim.h, "integrator.horizon": max(staged.integrator.horizon, sim.t_end)}
    run = {"integrator.h": "the simulation step simulation.h",
           "integrator.horizon": "max(integrator.horizon, simulation.t_end) of the simulation run"}
    return with_overrides(staged, final, "simulation run", run)


def _as_tree(value: Any) -> Any:
    """A Python value as the reader sees YAML: Scalars with their text, lists, dicts."""
    if isinstance(value, (list, tuple)):
        return [_as_tree(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _as_tree(v) for k, v in value.items()}
    if isinstance(value, bool):
        return Scalar(str(value).lower(), TAG + "bool")
    if isinstance(value, (int, sp.Integer)):
        return Scalar(str(int(value)), TAG + "int")
    if isinstance(value, sp.Rational):
        return Scalar(str(value), TAG + "str")           # "1/100": exact, read by parse_number
    if isinstance(value, float):
        return Scalar(repr(value), TAG + "float")
    if isinstance(value, Scalar):
        return value
    return Scalar(str(value), TAG + "str")


_PATH_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _set_path(data: Any, path: str, value: Any, source: str = "<override>") -> None:
    parts = [(m.group(1), m.group(2)) for m in _PATH_PART.finditer(path)]
    rebuilt = ""
    for key, index in parts:
        rebuilt += f"[{index}]" if key is None else (f".{key}" if rebuilt else key)
    if not parts or rebuilt != path:
        raise SpecError(source, echo(path), "not a dotted path such as design.a or simulation.x0[1]")
    node = data
    for depth, (key, index) in enumerate(parts):
        last = depth == len(parts) - 1
        if key is not None:
            if not isinstance(node, dict):
                raise SpecError(source, path, "not a mapping at this point of the path")
            if last:
                node[key] = value
            else:
                node = node.setdefault(key, {})
        else:
            k = int(index)
            if not isinstance(node, list) or k >= len(node):
                raise SpecError(source, path, f"index {k} is outside the list")
            if last:
                node[k] = value
            else:
                node = node[k]
