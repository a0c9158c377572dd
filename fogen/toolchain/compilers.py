"""The one registry of compilers and flags.

Everything that compiles C (the ctypes builds of verify/simulate, the size
report, the emitted Makefile, the tests) takes its flags from here, so the
warning set the emitted code promises and the Cortex-M4F flags exist once.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence

from fogen.core.errors import FogenError

#: The warning set the emitted C is clean under (every compiler).
WARNINGS = ("-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wconversion", "-Wdouble-promotion",
            "-Wshadow", "-Wundef", "-Wcast-qual")
C_WARNINGS = ("-Wmissing-prototypes", "-Wstrict-prototypes")      # C only
CXX_WARNINGS = ("-Wmissing-declarations",)                         # C++ only
#: C99 with the strict warning set: what fogen compiles its own builds with.
STRICT_FLAGS = ("-std=c99", *WARNINGS, *C_WARNINGS)
#: The optimisation of fogen's own host builds (verify, simulate: fogen.toolchain.cbuild), and of a
#: source longer than LARGE_SOURCE characters (a chain of order >= 7): gcc's time grows with the
#: length of the expression functions; -Og takes about half the time of -O2 there, and the step,
#: which the expression functions dominate, runs within ~10 % as fast (benchmarks/bench_codegen.py,
#: docs/benchmarks.md). The emitted Makefile and the firmware flags keep theirs.
HOST_OPT = "-O2"
HOST_OPT_LARGE = "-Og"
LARGE_SOURCE = 500_000


def host_opt(source: str) -> str:
    """The optimisation level fogen builds `source` (C text) with on the host."""
    return HOST_OPT_LARGE if len(source) > LARGE_SOURCE else HOST_OPT

CROSS_PREFIX = "arm-none-eabi-"
CROSS_CC = CROSS_PREFIX + "gcc"
CROSS_NM = CROSS_PREFIX + "nm"
CROSS_SIZE = CROSS_PREFIX + "size"
INSTALL_HINT = "run scripts/install-ci-deps.sh"

#: Cortex-M4F with its single-precision FPU (hard-float ABI).
CORTEX_M4_CPU = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
#: Firmware code generation: size-optimised, one section per function and object so the
#: linker's --gc-sections drops what is unused, no fused multiply-add (results stay
#: comparable with the host).
FIRMWARE_CODEGEN = ("-Os", "-ffp-contract=off", "-ffunction-sections", "-fdata-sections")

#: Each compiler the emitted C is checked with: its command and strict flags.
COMPILERS: dict[str, tuple[str, ...]] = {
    "gcc": ("gcc", "-std=c99", "-O2", *WARNINGS, *C_WARNINGS),
    "clang": ("clang", "-std=c99", "-O2", *WARNINGS, *C_WARNINGS),
    "g++": ("g++", "-x", "c++", "-std=c++11", "-O2", *WARNINGS, *CXX_WARNINGS),
    CROSS_CC: (CROSS_CC, *CORTEX_M4_CPU, "-Os", "-ffp-contract=off", "-std=c99", *WARNINGS, *C_WARNINGS),
}


class ToolchainMissing(FogenError):
    """A compiler or binary tool is not on PATH."""


def host_cc() -> str:
    """The host C compiler: $CC, else gcc, else cc."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise ToolchainMissing("no C compiler found (install gcc or set CC)")
    return cc


def require(*tools: str) -> None:
    """Raise ToolchainMissing naming every tool of `tools` not on PATH."""
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        raise ToolchainMissing(f"{', '.join(missing)} not installed: {INSTALL_HINT}")


def run_tool(command: Sequence[str]) -> str:
    """Run a compiler or binary tool; its output, or FogenError with the command and output."""
    try:
        proc = subprocess.run(list(command), stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              encoding="utf-8", errors="replace")
    except FileNotFoundError as exc:
        raise ToolchainMissing(f"{command[0]} not installed: {INSTALL_HINT}") from exc
    output = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise CompileError(command, output)
    return output


class CompileError(FogenError):
    """A compiler or linker invocation failed; carries its full output."""

    exit_code = 4

    def __init__(self, command: Sequence[str], output: str):
        self.command = list(command)
        self.output = output
        super().__init__("compile failed:\n  $ " + " ".join(self.command) + "\n" + output.rstrip())
