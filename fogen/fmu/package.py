"""The .fmu archive: the binary for this host, compiled at export, and the zip.

    platform_folder(fmi) -> "linux64" (FMI 2) | "x86_64-linux" (FMI 3) | ...
    compile_binary(files) -> bytes               the shared library binaries/<platform>/<id>.so
    archive(files, fmi, binary) -> bytes         the .fmu (deterministic zip)

The binary is compiled with the strict warning set of fogen.toolchain.compilers
(the FMI headers, third-party code, as system headers), one process per C file,
with hidden visibility (only the FMI functions are exported, so two FMUs of the
same spec in one process cannot bind each other's <name>_* symbols) and unused
sections dropped at the link.
"""

from __future__ import annotations

import hashlib
import io
import os
import platform
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from fogen.core.errors import FogenError
from fogen.core.files import write_atomic
from fogen.fmu.sources import FmuFiles
from fogen.toolchain.cbuild import LIBRARY, cached_library
from fogen.toolchain.compilers import C_WARNINGS, WARNINGS, CompileError, host_cc

#: How the FMU's C files are compiled (besides the strict warnings), each on its own (in parallel),
#: and how they are linked.
COMPILE_FLAGS = ("-std=c99", "-O2", "-fPIC", "-fvisibility=hidden", "-ffunction-sections", "-fdata-sections")
LINK_FLAGS = ("-shared", "-Wl,--gc-sections", "-s")
_ARCH = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)        # a fixed timestamp: the same files give the same archive


def platform_folder(fmi: int) -> str:
    """The binaries/ folder of this host (FMI 2: linux64; FMI 3: <arch>-linux)."""
    system, machine = platform.system(), platform.machine().lower()
    if system != "Linux" or machine not in _ARCH:
        raise FogenError(f"fogen fmu builds the binary on Linux (x86_64 or aarch64) only; this is {system} "
                         f"{machine}")
    if fmi == 2:
        return "linux64" if _ARCH[machine] == "x86_64" else f"linux-{_ARCH[machine]}"
    return f"{_ARCH[machine]}-linux"


def compile_binary(files: FmuFiles, cc: str | None = None) -> bytes:
    """The shared library of the FMU, compiled from its sources on this host; kept in fogen's
    compile cache (fogen.toolchain.cbuild), keyed by the sources, the compiler and the flags."""
    cc = cc or host_cc()
    warnings = (*WARNINGS, *C_WARNINGS)
    compiles = [[cc, *COMPILE_FLAGS, *warnings, "-isystem", "fmi", "-c", f"src/{c}", "-o", f"src/{c}.o"]
                for c in files.compiled]
    link = [cc, *LINK_FLAGS, *(f"src/{c}.o" for c in files.compiled), "-o", LIBRARY, "-lm"]

    def build(folder: Path) -> None:
        (folder / "src").mkdir()
        (folder / "fmi").mkdir()
        for name, text in files.sources.items():
            write_atomic(folder / "src" / name, text)
        for name, data in files.fmi_headers.items():
            write_atomic(folder / "fmi" / name, data)
        with ThreadPoolExecutor(max(1, min(len(compiles), os.cpu_count() or 1))) as pool:
            list(pool.map(lambda cmd: _run(cmd, folder), compiles))
        _run(link, folder)
        shutil.rmtree(folder / "src")
        shutil.rmtree(folder / "fmi")

    key = repr((sorted(files.sources.items()), sorted((n, hashlib.sha256(d).hexdigest())
                                                      for n, d in files.fmi_headers.items()), compiles, link))
    return cached_library(key, build).read_bytes()


def _run(command: list[str], cwd: Path) -> None:
    proc = subprocess.run(command, cwd=cwd, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          encoding="utf-8", errors="replace")
    if proc.returncode != 0:
        raise CompileError(command, proc.stdout + proc.stderr)


def archive(files: FmuFiles, fmi: int, binary: bytes) -> bytes:
    """The .fmu: modelDescription.xml, binaries/<platform>/<id>.so, sources/ (zip, entries in a
    fixed order with a fixed time)."""
    entries = [("modelDescription.xml", files.model_description.encode(), 0o644),
               (f"binaries/{platform_folder(fmi)}/{files.identifier}.so", binary, 0o755)]
    entries += [(f"sources/{name}", text.encode(), 0o644) for name, text in sorted(files.sources.items())]
    entries += [(f"sources/{name}", data, 0o644) for name, data in sorted(files.fmi_headers.items())]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data, mode in entries:
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = mode << 16
            zf.writestr(info, data, compresslevel=9)
    return buf.getvalue()
