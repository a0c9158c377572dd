"""Process entry points of the scheme-cache concurrency test (spawned: importable by name)."""

from __future__ import annotations

import json

ARGS = (0.7, 0.01, 1.0, 1e-6, True, 4, 10.0)     # a cheap design (alpha, h, horizon, tol, graded, window, margin)


def design_at_once(barrier, queue) -> None:
    """Wait for every worker, then design through the (empty) cache."""
    from fogen.fractional.scheme_cache import cached_scheme, scheme_to_plain

    barrier.wait()
    queue.put(json.dumps(scheme_to_plain(cached_scheme(*ARGS))))


def write_and_read(barrier, queue, rounds: int) -> None:
    """Overwrite the same entry `rounds` times while the others do too, reading it back each time."""
    from fogen.fractional.scheme_cache import (cached_scheme, entry_key, entry_path, load_entry,
                                               scheme_to_plain, store_entry)

    scheme = cached_scheme(*ARGS)
    key = entry_key(*ARGS)
    path = entry_path(key)
    barrier.wait()
    bad = 0
    for _ in range(rounds):
        store_entry(path, key, scheme)
        got = load_entry(path, key)
        bad += got is None or got != scheme
    queue.put(json.dumps({"bad": bad, "scheme": scheme_to_plain(scheme)}))
