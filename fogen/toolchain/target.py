"""Cortex-M4F firmware objects and what is in them.

Product side of the cross toolchain (arm-none-eabi-gcc, -nm, -size): compile
one emitted source to a firmware object with the flags of
fogen.toolchain.compilers (the same the emitted Makefile uses), and read back
sections, per-function stack frames (gcc -fstack-usage) and soft-double
helper references. Running code on an emulated board is test infrastructure
(tests/support/qemu.py).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from fogen.core.errors import FogenError
from fogen.toolchain.compilers import (
    CORTEX_M4_CPU,
    CROSS_CC,
    CROSS_NM,
    CROSS_SIZE,
    FIRMWARE_CODEGEN,
    INSTALL_HINT,
    CompileError,
    ToolchainMissing,
    require,
    run_tool,
)

__all__ = ["CORTEX_M4_CPU", "CROSS_CC", "CROSS_NM", "CROSS_SIZE", "FIRMWARE_CODEGEN", "INSTALL_HINT",
           "CompileError", "ToolchainMissing", "OBJECT_FLAGS", "SOURCE_CFLAGS", "TargetError",
           "compile_object", "size_report", "stack_usage", "dynamic_stack_functions",
           "undefined_double_helpers", "define_flags"]

#: Object builds: firmware code generation plus debug info (adds no allocated bytes) and a
#: stack-usage file beside the object.
OBJECT_FLAGS = (*CORTEX_M4_CPU, *FIRMWARE_CODEGEN, "-g", "-fstack-usage", "--specs=nano.specs")
SOURCE_CFLAGS = ("-std=c99", "-Wall", "-Wextra")


class TargetError(FogenError):
    """A cross build failed or its output could not be read."""


def define_flags(defines: Mapping[str, object] | None) -> list[str]:
    flags = []
    for name, value in (defines or {}).items():
        flags.append(f"-D{name}" if value is None or value == "" else f"-D{name}={value}")
    return flags


def compile_object(
    source: Path,
    out_obj: Path,
    include_dirs: Iterable[Path] = (),
    defines: Mapping[str, str] | None = None,
    extra_cflags: Sequence[str] | None = None,
) -> Path:
    """Cross-compile one C file to a Cortex-M4F object (OBJECT_FLAGS + SOURCE_CFLAGS, then
    include_dirs, defines, extra_cflags); the .su stack-usage file lands beside the object."""
    require(CROSS_CC)
    source, out_obj = Path(source), Path(out_obj)
    out_obj.parent.mkdir(parents=True, exist_ok=True)
    command = [CROSS_CC, *OBJECT_FLAGS, *SOURCE_CFLAGS, *(f"-I{Path(d)}" for d in include_dirs),
               *define_flags(defines), *(extra_cflags or ()), "-c", str(source), "-o", str(out_obj)]
    run_tool(command)
    return out_obj


# --------------------------------------------------------------------------
# inspecting objects


def size_report(obj_or_elf: Path) -> dict[str, int]:
    """``arm-none-eabi-size`` (Berkeley format) of an object, archive or ELF.

    Returns ``{"text", "data", "bss", "total"}`` in bytes (summed over the
    members of an archive). text includes rodata; data is initialised RAM
    (it also occupies flash); bss is zeroed RAM.
    """
    require(CROSS_SIZE)
    out = run_tool([CROSS_SIZE, "-B", "-d", str(obj_or_elf)])
    totals = {"text": 0, "data": 0, "bss": 0, "total": 0}
    rows = 0
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 4 and all(p.isdigit() for p in parts[:4]):
            for key, raw in zip(("text", "data", "bss", "total"), parts[:4]):
                totals[key] += int(raw)
            rows += 1
    if rows == 0:
        raise TargetError(f"cannot parse {CROSS_SIZE} output for {obj_or_elf}:\n{out}")
    return totals


def _su_paths(su_files: Path | str | Iterable[Path | str]) -> list[Path]:
    if isinstance(su_files, (str, Path)):
        su_files = [su_files]
    paths: list[Path] = []
    for p in map(Path, su_files):
        paths.extend(sorted(p.glob("*.su")) if p.is_dir() else [p])
    return paths


def _su_entries(su_files) -> list[tuple[str, int, str]]:
    entries = []
    for path in _su_paths(su_files):
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            if not line.strip():
                continue
            fields = line.split("\t")
            if len(fields) < 3 or not fields[1].strip().isdigit():
                raise TargetError(f"{path}: unexpected stack-usage line: {line!r}")
            name = fields[0].rsplit(":", 1)[-1]
            entries.append((name, int(fields[1]), fields[2].strip()))
    return entries


def stack_usage(su_files: Path | str | Iterable[Path | str]) -> dict[str, int]:
    """Per-function stack frame sizes (bytes) from gcc ``-fstack-usage``.

    Accepts ``.su`` files and/or directories (all ``*.su`` inside). Keys are
    function names; if two files define a function of the same name (two
    ``static`` helpers) the larger frame is kept. Frames are each function's
    own, not including callees. See :func:`dynamic_stack_functions`.
    """
    usage: dict[str, int] = {}
    for name, size, _ in _su_entries(su_files):
        usage[name] = max(size, usage.get(name, 0))
    return usage


def dynamic_stack_functions(su_files: Path | str | Iterable[Path | str]) -> list[str]:
    """Functions whose frame is not static (VLA/alloca: "dynamic[,bounded]")."""
    return sorted({name for name, _, qual in _su_entries(su_files) if qual != "static"})


_DOUBLE_HELPER = re.compile(
    r"^__aeabi_(?:d|cd)\w*$"  # __aeabi_dadd, __aeabi_dmul, __aeabi_d2f, __aeabi_cdcmple ...
    r"|^__aeabi_\w+2d$"  # __aeabi_f2d, __aeabi_i2d, __aeabi_ui2d, __aeabi_l2d ...
    r"|^__[a-z]+df[a-z0-9]*$"  # generic libgcc: __adddf3, __extendsfdf2, __fixdfsi ...
)


def undefined_double_helpers(obj: Path) -> list[str]:
    """Double-precision soft-float helpers an object refers to.

    Runs ``arm-none-eabi-nm`` and returns the sorted ``__aeabi_d*`` symbols
    plus the other double helpers (``__aeabi_cd*`` compares, ``__aeabi_*2d``
    conversions such as ``__aeabi_f2d``, generic ``__*df*`` libgcc names).
    In an object they are undefined references; in a linked ELF they show
    up as defined. A float-only build must return ``[]``.
    """
    require(CROSS_NM)
    out = run_tool([CROSS_NM, str(obj)])
    names = set()
    for line in out.splitlines():
        parts = line.split()
        if parts and _DOUBLE_HELPER.match(parts[-1]):
            names.add(parts[-1])
    return sorted(names)
