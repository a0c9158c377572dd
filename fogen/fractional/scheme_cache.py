"""On-disk cache of designed fixed-memory schemes (JSON, never pickle).

A design (kernel fit, 40-digit mode coefficients, start-up tables) costs
0.3-1 s; every `fogen build`, `verify` and `simulate` needs one. An entry
lives in `cache_dir("schemes")` (fogen.core.cache) under the SHA-256 of its
key: every argument of `design_scheme` (floats as float.hex), fogen's
version, a hash of the source of fogen/fractional (any change to the
design code invalidates every entry) and the versions of mpmath (it computes
the tables) and numpy (its elementwise arithmetic runs the fit). The design
itself does not depend on the machine (fogen/fractional/detmath.py), so
neither does an entry. The entry holds the key, the scheme
and the SHA-256 of the scheme's JSON; an entry that does not parse, whose key
or checksum differs, or that is not a regular file owned by the user is
ignored, recomputed and overwritten. JSON floats round-trip exactly (repr is
the shortest exact decimal), so a cached scheme is bit-identical to a fresh one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import stat
from functools import lru_cache
from pathlib import Path
from typing import Any

import mpmath
import numpy as np

from fogen import __version__
from fogen.core.cache import cache_dir
from fogen.core.files import write_atomic
from fogen.fractional.fixed_memory import FixedMemoryScheme, Startup, design_scheme_fresh

FORMAT = 3                    # 2: deterministic design, P, Q, r_edge, G dropped; 3: entries {key, sha256, payload}
SUBDIR = "schemes"


@lru_cache(maxsize=1)
def source_hash() -> str:
    """SHA-256 over the Python source of fogen/fractional (names and bytes)."""
    h = hashlib.sha256()
    for src in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(src.name.encode() + b"\0" + src.read_bytes() + b"\0")
    return h.hexdigest()


def entry_key(alpha: float, h: float, horizon: float, tol: float, graded_startup: bool,
              window: int, margin: float) -> dict[str, Any]:
    return {"format": FORMAT, "fogen": __version__, "source": source_hash(),
            "mpmath": mpmath.__version__, "numpy": np.__version__,
            "alpha": float(alpha).hex(), "h": float(h).hex(), "horizon": float(horizon).hex(),
            "tol": float(tol).hex(), "graded_startup": bool(graded_startup), "window": int(window),
            "margin": float(margin).hex()}


def entry_path(key: dict[str, Any]) -> Path:
    return json_entry_path(SUBDIR, key)


def scheme_to_plain(scheme: FixedMemoryScheme) -> dict[str, Any]:
    return dataclasses.asdict(scheme)


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def _build(cls, d: dict[str, Any]):
    names = [f.name for f in dataclasses.fields(cls)]
    if not isinstance(d, dict) or sorted(d) != sorted(names):
        raise ValueError(f"fields of {cls.__name__} differ")
    return cls(**{k: _tuples(v) for k, v in d.items()})


def scheme_from_plain(d: dict[str, Any]) -> FixedMemoryScheme:
    d = dict(d)
    for part in ("plain", "graded"):
        if d.get(part) is not None:
            d[part] = _build(Startup, d[part])
    return _build(FixedMemoryScheme, d)


def _checksum(plain: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest()


def load_json(path: Path, key: dict[str, Any]) -> Any | None:
    """The payload of a cache entry {key, sha256, payload}, or None when the entry is missing,
    not a regular file of this user, for another key or corrupt."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or (hasattr(os, "getuid") and st.st_uid != os.getuid()):
            return None
        with os.fdopen(fd, "rb") as fh:
            fd = -1
            entry = json.loads(fh.read().decode())
        if entry.get("key") != key or entry.get("sha256") != _checksum(entry["payload"]):
            return None
        return entry["payload"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    finally:
        if fd >= 0:
            os.close(fd)


def store_json(path: Path, key: dict[str, Any], payload: Any) -> None:
    text = json.dumps({"key": key, "sha256": _checksum(payload), "payload": payload}, sort_keys=True)
    write_atomic(path, text.encode(), mode=0o600)


def json_entry_path(subdir: str, key: dict[str, Any]) -> Path:
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
    return cache_dir(subdir) / f"{digest[:40]}.json"


def load_entry(path: Path, key: dict[str, Any]) -> FixedMemoryScheme | None:
    """The cached scheme, or None when the entry is missing, foreign or corrupt."""
    plain = load_json(path, key)
    try:
        return None if plain is None else scheme_from_plain(plain)
    except (ValueError, KeyError, TypeError, AttributeError):
        return None


def store_entry(path: Path, key: dict[str, Any], scheme: FixedMemoryScheme) -> None:
    store_json(path, key, scheme_to_plain(scheme))


def cached_scheme(alpha: float, h: float, horizon: float, tol: float, graded_startup: bool,
                  window: int, margin: float) -> FixedMemoryScheme:
    """design_scheme_fresh(...) through the disk cache (alpha = 1 is not cached: nothing to design)."""
    args = (alpha, h, horizon, tol, graded_startup, window, margin)
    try:
        key = entry_key(*args)
    except (TypeError, ValueError):
        return design_scheme_fresh(*args)          # let the design report the bad argument
    if float(alpha) == 1.0:
        return design_scheme_fresh(*args)
    path = entry_path(key)
    scheme = load_entry(path, key)
    if scheme is None:
        scheme = design_scheme_fresh(*args)        # raises on invalid arguments: nothing stored
        store_entry(path, key, scheme)
    return scheme
