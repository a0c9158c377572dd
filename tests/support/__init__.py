"""Test-only harnesses and helpers (not part of the fogen package)."""
