"""Cross-build C for a Cortex-M4F and run it under QEMU.

Test infrastructure (not part of the fogen package): it lets a test compile
the same C source for the host and for an embedded target and compare what
the two print, bit for bit. Firmware objects and their sizes are product
code: fogen.toolchain.target.

Target
    QEMU machine ``mps2-an386``: Arm MPS2 board, AN386 FPGA image,
    Cortex-M4 with the FPv4-SP single-precision FPU. Doubles run in
    software (libgcc ``__aeabi_d*``), floats on the FPU.

Memory map (QEMU ``hw/arm/mps2.c``, AN385/AN386)
    ``0x00000000-0x003fffff``  ZBT SSRAM1, 4 MiB: vector table, code,
    rodata and the load image of ``.data`` (used as flash).
    ``0x20000000-0x203fffff``  ZBT SSRAM2&3, 4 MiB: ``.data``, ``.bss``,
    heap, then the stack at the top (64 KiB unless ``stack_size=``).

Harness (``tests/support/target/``)
    ``startup.S``     vector table and reset handler: sets SP, enables
                      the FPU (CPACR |= 0xF << 20; dsb; isb), sets
                      FPSCR = 0 (round to nearest, no flush-to-zero, no
                      default NaN), paints the stack, copies ``.data``,
                      zeroes ``.bss``, runs constructors, calls ``main``
                      and passes its return value to ``exit()``.
    ``syscalls.c``    newlib stubs over Arm semihosting.
    ``harness.c``     fault reporter, stack high-water mark, ``fgt_exit``.
    ``semihost.h``    the ``bkpt 0xAB`` call and the exit sequence.
    ``fogen_target.h`` host/target print helpers (``fgt_print_f64`` ...).
    ``mps2_an386.ld`` linker script; ``target.mk`` the same build for make.

Compile flags (:data:`OBJECT_FLAGS` of fogen.toolchain.target)
    ``-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os
    -ffunction-sections -fdata-sections -ffp-contract=off -g
    -fstack-usage --specs=nano.specs``; harness sources add
    ``-std=c99 -Wall -Wextra -Werror``, given sources ``-std=c99 -Wall
    -Wextra`` (``extra_cflags`` come last and win). ``-ffp-contract=off``
    keeps gcc from fusing ``a*b+c`` into ``vfma`` so results stay
    comparable with the host. Link: ``-nostartfiles -u _printf_float
    -T mps2_an386.ld -Wl,--gc-sections ... -lm`` (newlib-nano libc).

How output and exit status travel
    ``printf``/``puts`` on stdout go through newlib-nano to ``_write``,
    which writes to the semihosting console handle ``:tt`` ("w"); QEMU
    prints it on its own stdout. stderr (``:tt`` "a") and fault reports
    (``SYS_WRITE0``) land on QEMU's stderr. ``exit(status)`` (and a return
    from ``main``) ends in ``SYS_EXIT_EXTENDED`` with
    ``ADP_Stopped_ApplicationExit`` and the status, so QEMU exits with
    ``status & 0xff``. A fault exits with 125 (``FGT_EXIT_FAULT``),
    ``abort()``/a failed ``assert`` with 134 (128 + SIGABRT).
    Results meant for comparison are printed as
    ``FGT <name> f64|f32 <ieee hex bits> <decimal>`` lines (see
    ``fogen_target.h``) and read back with :func:`parse_values`.

QEMU command line (:func:`qemu_command`)::

    qemu-system-arm -M mps2-an386 -cpu cortex-m4 -nographic -monitor none
        -serial null -semihosting-config enable=on,target=native
        -kernel app.elf
"""

from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from fogen.toolchain.compilers import (
    CORTEX_M4_CPU,
    CROSS_CC,
    CROSS_NM,
    CROSS_SIZE,
    INSTALL_HINT,
    CompileError,
    ToolchainMissing,
    host_cc,
    require,
    run_tool,
)
from fogen.toolchain.target import (  # re-exported: tests reach every target tool through here
    OBJECT_FLAGS,
    SOURCE_CFLAGS,
    TargetError,
    define_flags,
    dynamic_stack_functions,
    size_report,
    stack_usage,
    undefined_double_helpers,
)

__all__ = ["CORTEX_M4_CPU", "CROSS_CC", "CROSS_NM", "CROSS_SIZE", "INSTALL_HINT", "CompileError",
           "ToolchainMissing", "TargetError", "OBJECT_FLAGS", "SOURCE_CFLAGS", "HARNESS_DIR",
           "missing_tools", "toolchain_available", "compile_object", "cross_compile", "host_compile",
           "run_qemu", "run_host", "parse_values", "ulp_distance", "size_report", "stack_usage",
           "dynamic_stack_functions", "undefined_double_helpers", "QemuTimeout", "RunTimeout"]

HARNESS_DIR = Path(__file__).resolve().parent / "target"
LINKER_SCRIPT = HARNESS_DIR / "mps2_an386.ld"
HARNESS_SOURCES = ("startup.S", "syscalls.c", "harness.c")

QEMU = "qemu-system-arm"
QEMU_MACHINE = "mps2-an386"
QEMU_CPU = "cortex-m4"

HARNESS_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror")
TARGET_DEFINES = {"FGT_BARE_METAL": "1"}
LINK_FLAGS = (
    "-nostartfiles",
    "-u",
    "_printf_float",
    "-Wl,--gc-sections",
)
LINK_LIBS = ("-lm",)

HOST_CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra")

# Exit statuses the harness produces by itself (see fogen_target.h).
EXIT_FAULT = 125
EXIT_ABORT = 134


class RunTimeout(TargetError):
    """A program did not exit in time and was killed; carries partial output."""

    def __init__(self, command: Sequence[str], timeout: float, stdout: str, stderr: str):
        self.command = list(command)
        self.timeout = timeout
        self.stdout = stdout
        self.stderr = stderr
        super().__init__(
            f"{Path(self.command[0]).name} did not exit within {timeout:g} s and was killed:\n  $ "
            + " ".join(self.command)
            + (f"\n--- stdout ---\n{stdout.rstrip()}" if stdout else "")
            + (f"\n--- stderr ---\n{stderr.rstrip()}" if stderr else "")
        )


class QemuTimeout(RunTimeout):
    """QEMU did not exit in time and was killed."""


@dataclass(frozen=True)
class RunResult:
    """Output and exit status of one program run (QEMU or host)."""

    stdout: str
    exit_status: int
    stderr: str = ""
    seconds: float = 0.0
    command: tuple[str, ...] = field(default=(), repr=False)

    @property
    def ok(self) -> bool:
        return self.exit_status == 0


QemuResult = RunResult


# --------------------------------------------------------------------------
# toolchain


def missing_tools() -> list[str]:
    """Names of the required target tools that are not on PATH."""
    needed = (CROSS_CC, CROSS_NM, CROSS_SIZE, QEMU)
    return [tool for tool in needed if shutil.which(tool) is None]


def toolchain_available() -> bool:
    """True when arm-none-eabi-gcc (with nm/size) and qemu-system-arm exist."""
    return not missing_tools()


# --------------------------------------------------------------------------
# building


def compile_object(
    source: Path,
    out_obj: Path,
    include_dirs: Iterable[Path] = (),
    defines: Mapping[str, str] | None = None,
    extra_cflags: Sequence[str] | None = None,
    *,
    strict: bool = False,
) -> Path:
    """Cross-compile one C (or .S) file to an object for the Cortex-M4F.

    Uses :data:`OBJECT_FLAGS` (so a ``.su`` stack-usage
    file lands next to the object), the harness include dir, -DFGT_BARE_METAL=1,
    then ``include_dirs``, ``defines`` and ``extra_cflags`` in that order.
    ``strict`` selects the harness warning set (with ``-Werror``).
    """
    require(CROSS_CC)
    source = Path(source)
    out_obj = Path(out_obj)
    out_obj.parent.mkdir(parents=True, exist_ok=True)
    warn = HARNESS_CFLAGS if strict else SOURCE_CFLAGS
    if source.suffix in (".S", ".s"):
        warn = ()
    command = [
        CROSS_CC,
        *OBJECT_FLAGS,
        *warn,
        *define_flags(TARGET_DEFINES),
        f"-I{HARNESS_DIR}",
        *(f"-I{Path(d)}" for d in include_dirs),
        *define_flags(defines),
        *(extra_cflags or ()),
        "-c",
        str(source),
        "-o",
        str(out_obj),
    ]
    run_tool(command)
    return out_obj


def _object_names(sources: Sequence[Path]) -> list[str]:
    names: list[str] = []
    seen: set[str] = set()
    for i, src in enumerate(sources):
        name = Path(src).stem
        if name in seen:
            name = f"{name}_{i}"
        seen.add(name)
        names.append(name + ".o")
    return names


def build_dir_for(out_elf: Path) -> Path:
    """Directory holding the objects, .su files and map of ``out_elf``."""
    out_elf = Path(out_elf)
    return out_elf.parent / (out_elf.name + ".build")


def cross_compile(
    sources: list[Path],
    include_dirs: list[Path],
    out_elf: Path,
    defines: dict[str, str] | None = None,
    extra_cflags: list[str] | None = None,
    *,
    stack_size: int | None = None,
    extra_ldflags: list[str] | None = None,
) -> Path:
    """Build a QEMU mps2-an386 executable from the harness + ``sources``.

    One of ``sources`` must define ``int main(void)``. Objects, ``.su``
    files and ``<elf>.map`` go to :func:`build_dir_for` ``(out_elf)``;
    ``defines`` and ``extra_cflags`` apply to ``sources`` only (the harness
    is always built with its own strict flags). Raises
    :class:`CompileError` with the compiler/linker output on failure and
    :class:`ToolchainMissing` when the cross compiler is absent.
    """
    require(CROSS_CC)
    out_elf = Path(out_elf)
    build = build_dir_for(out_elf)
    build.mkdir(parents=True, exist_ok=True)

    objects: list[Path] = []
    for name in HARNESS_SOURCES:
        src = HARNESS_DIR / name
        objects.append(
            compile_object(src, build / ("fgt_" + Path(name).stem + ".o"), strict=True)
        )
    sources = [Path(s) for s in sources]
    if not sources:
        raise TargetError("cross_compile: no sources given (one must define main)")
    for src, obj in zip(sources, _object_names(sources)):
        objects.append(compile_object(src, build / obj, include_dirs, defines, extra_cflags))

    ldflags = [*LINK_FLAGS, f"-T{LINKER_SCRIPT}", f"-Wl,-Map={build / (out_elf.stem + '.map')}"]
    if stack_size is not None:
        ldflags.append(f"-Wl,--defsym=__stack_size={int(stack_size)}")
    command = [
        CROSS_CC,
        *CORTEX_M4_CPU,
        "--specs=nano.specs",
        *ldflags,
        *(extra_ldflags or ()),
        *map(str, objects),
        *LINK_LIBS,
        "-o",
        str(out_elf),
    ]
    run_tool(command)
    return out_elf


def host_compile(
    sources: list[Path],
    include_dirs: list[Path],
    out_exe: Path,
    defines: dict[str, str] | None = None,
    extra_cflags: list[str] | None = None,
) -> Path:
    """Build the same sources natively (``$CC`` or gcc, :data:`HOST_CFLAGS`).

    The harness include dir is on the path, so ``fogen_target.h`` works; the
    target-only parts of it are off (no FGT_BARE_METAL).
    """
    cc = host_cc()
    out_exe = Path(out_exe)
    out_exe.parent.mkdir(parents=True, exist_ok=True)
    command = [
        cc,
        *HOST_CFLAGS,
        f"-I{HARNESS_DIR}",
        *(f"-I{Path(d)}" for d in include_dirs),
        *define_flags(defines),
        *(extra_cflags or ()),
        *(str(Path(s)) for s in sources),
        "-lm",
        "-o",
        str(out_exe),
    ]
    run_tool(command)
    return out_exe


# --------------------------------------------------------------------------
# running


def qemu_command(elf: Path) -> list[str]:
    """The QEMU command line that runs ``elf`` with semihosting."""
    return [
        QEMU,
        "-M",
        QEMU_MACHINE,
        "-cpu",
        QEMU_CPU,
        "-nographic",
        "-monitor",
        "none",
        "-serial",
        "null",
        "-semihosting-config",
        "enable=on,target=native",
        "-kernel",
        str(elf),
    ]


def _text(data: str | bytes | None) -> str:
    if data is None:
        return ""
    if isinstance(data, bytes):
        return data.decode("utf-8", errors="replace")
    return data


def _run_program(command: list[str], timeout: float, on_timeout: type[RunTimeout]) -> RunResult:
    start = time.monotonic()
    try:
        proc = subprocess.run(
            command,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            encoding="utf-8",
            errors="replace",
            timeout=timeout,
        )
    except subprocess.TimeoutExpired as exc:  # run() has killed the child
        raise on_timeout(command, timeout, _text(exc.stdout), _text(exc.stderr)) from None
    return RunResult(
        stdout=proc.stdout,
        exit_status=proc.returncode,
        stderr=proc.stderr,
        seconds=time.monotonic() - start,
        command=tuple(command),
    )


def run_qemu(elf: Path, timeout: float = 60.0) -> QemuResult:
    """Run ``elf`` on QEMU mps2-an386; kill it after ``timeout`` seconds.

    Returns stdout (the program's stdout), stderr (its stderr, fault
    reports and QEMU's own messages) and the exit status (main's return
    value or exit() argument, modulo 256). Raises :class:`QemuTimeout`
    (with the partial output) when QEMU had to be killed.
    """
    require(QEMU)
    elf = Path(elf)
    if not elf.is_file():
        raise TargetError(f"no such ELF file: {elf}")
    return _run_program(qemu_command(elf), timeout, QemuTimeout)


def run_host(exe: Path, timeout: float = 60.0) -> RunResult:
    """Run a host executable built by :func:`host_compile`."""
    return _run_program([str(Path(exe).resolve())], timeout, RunTimeout)


# --------------------------------------------------------------------------
# reading results


@dataclass(frozen=True)
class Value:
    """One ``FGT <name> <kind> <field> ...`` line: kind is f64, f32 or int."""

    kind: str
    bits: int
    value: float | int


_VALUE_LINE = re.compile(r"^FGT (\S+) (f64|f32|int) (\S+)", re.MULTILINE)


def parse_values(text: str) -> dict[str, Value]:
    """Read the ``fgt_print_*`` lines of a program's stdout.

    Floating values are rebuilt from their hex bit patterns, so they are
    exact. Raises ValueError on a repeated name.
    """
    values: dict[str, Value] = {}
    for m in _VALUE_LINE.finditer(text):
        name, kind, raw = m.groups()
        if kind == "f64":
            bits = int(raw, 16)
            value: float | int = struct.unpack("<d", bits.to_bytes(8, "little"))[0]
        elif kind == "f32":
            bits = int(raw, 16)
            value = struct.unpack("<f", bits.to_bytes(4, "little"))[0]
        else:
            value = int(raw)
            bits = value
        if name in values:
            raise ValueError(f"value {name!r} printed twice")
        values[name] = Value(kind, bits, value)
    return values


def ulp_distance(a: Value, b: Value) -> int:
    """Number of representable values between two f64 or two f32 results.

    0 for identical bits (and for +0 vs -0 or two NaNs); a huge number when
    only one is NaN.
    """
    if a.kind != b.kind or a.kind not in ("f64", "f32"):
        raise ValueError(f"cannot compare {a.kind} with {b.kind} in ulps")
    width = 64 if a.kind == "f64" else 32
    a_nan, b_nan = math.isnan(a.value), math.isnan(b.value)
    if a_nan or b_nan:
        return 0 if a_nan and b_nan else 1 << width
    sign = 1 << (width - 1)

    def ordered(bits: int) -> int:
        return -(bits ^ sign) if bits & sign else bits

    return abs(ordered(a.bits) - ordered(b.bits))


