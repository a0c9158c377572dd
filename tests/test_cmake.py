"""The emitted CMake project (CMakeLists.txt, arm-none-eabi.cmake) and the example
main_<name>.c: configured and built with CMake for the host (library and example,
which runs) and for the Cortex-M4F with the toolchain file (library; the example
linked against the QEMU harness of tests/support/qemu.py and run on QEMU), all under
the strict flags with -Werror. The compile commands CMake records must carry the
flags of the one registry (fogen.toolchain.compilers), and the NO_SIM option must
leave exactly the simulation group out of the library."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import pytest

from fogen.codegen.emit import emit
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.frontend.spec import load_spec
from fogen.toolchain.compilers import C_WARNINGS, CORTEX_M4_CPU, FIRMWARE_CODEGEN, WARNINGS
from support import qemu
from support.helpers import EXAMPLES, require_toolchain

NAME = "paper_second_order"
OPT = NAME.upper()


def require_cmake() -> None:
    if shutil.which("cmake") is not None:
        return
    if os.environ.get("FOGEN_REQUIRE_TARGET") == "1":
        pytest.fail("cmake not installed (FOGEN_REQUIRE_TARGET=1)")
    pytest.skip("cmake not installed")


def generator() -> list[str]:
    return ["-G", "Ninja"] if shutil.which("ninja") else ["-G", "Unix Makefiles"]


def cmake(*args, cwd=None) -> subprocess.CompletedProcess:
    proc = subprocess.run(["cmake", *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          stdin=subprocess.DEVNULL, env={**os.environ, "CFLAGS": "", "LDFLAGS": ""})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def configure_and_build(src, build, *options) -> list[dict]:
    cmake("-S", src, "-B", build, *generator(), "-DCMAKE_EXPORT_COMPILE_COMMANDS=ON", *options)
    out = cmake("--build", build, "--verbose")
    assert "warning:" not in out.stdout + out.stderr
    return json.loads((build / "compile_commands.json").read_text())


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """The emitted folder of the bundled example, double and float."""
    ctrl = derive(build_model(load_spec(EXAMPLES / f"{NAME}.yaml")))
    out = {}
    for precision in ("double", "float"):
        code = emit(ctrl, precision)
        folder = tmp_path_factory.mktemp(f"gen_{precision}") / NAME
        folder.mkdir()
        for file, text in code.files.items():
            (folder / file).write_text(text)
        out[precision] = folder
    return out


def command_of(commands: list[dict], source: str) -> str:
    return next(c["command"] for c in commands if c["file"].endswith(source))


def strict_flags() -> tuple[str, ...]:
    return (*WARNINGS, *C_WARNINGS)


def check_example_output(text: str) -> list[float]:
    """The example's lines: two runs with one refused sample each, the second run the
    same as the first; returns the numbers of the first run's table."""
    runs = re.findall(r"^run (\d): (\d+) samples taken, (\d+) refused", text, re.MULTILINE)
    assert [(r, int(taken), int(refused)) for r, taken, refused in runs] == [("1", 299, 1), ("2", 299, 1)]
    assert "repeats the first exactly" in text
    assert re.search(r"sample 150: status 1, not taken", text)          # the lost measurement: ERR_INPUT = 1
    table = re.findall(r"^  t = .*$", text, re.MULTILINE)
    assert len(table) == 5
    return [float(v) for line in table for v in re.findall(r"= *(-?[0-9.]+(?:e[-+]?\d+)?)", line)]


@pytest.mark.parametrize("precision", ["double", "float"])
def test_host_library_and_example(folders, tmp_path, precision):
    """Host: the library and the example under the strict flags; the example runs the
    documented loop and exits 0 (its reset repeats the first run exactly)."""
    require_cmake()
    build = tmp_path / "build"
    commands = configure_and_build(folders[precision], build, f"-DFOGEN_{OPT}_STRICT=ON")
    lib = command_of(commands, f"{NAME}.c")
    example = command_of(commands, f"main_{NAME}.c")
    for cmd in (lib, example):
        assert all(f in cmd.split() for f in strict_flags()), cmd
        assert "-std=c99" in cmd.split() and f"-D{OPT}_NO_SIM" in cmd.split()
    proc = subprocess.run([str(build / f"{NAME}_example")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    check_example_output(proc.stdout)


def test_libm_is_linked_and_strict_is_off_by_default(folders, tmp_path):
    """Without options: no warning flags of fogen's (the user's build decides), and the
    example links through the library's PUBLIC libm (forgetting -lm is not possible)."""
    require_cmake()
    build = tmp_path / "build"
    commands = configure_and_build(folders["double"], build)
    assert not set(strict_flags()) & set(command_of(commands, f"{NAME}.c").split())
    assert f"FOGEN_{OPT}_HAVE_LIBM:INTERNAL=1" in (build / "CMakeCache.txt").read_text()
    if shutil.which("ninja"):
        link = cmake("--build", build, "--", "-t", "commands", f"{NAME}_example").stdout.splitlines()[-1]
    else:
        link = (build / "CMakeFiles" / f"{NAME}_example.dir" / "link.txt").read_text()
    assert f"main_{NAME}.c.o" in link and re.search(r"\s-lm(\s|$)", link), link


def test_no_sim_option_leaves_exactly_the_simulation_group_out(folders, tmp_path):
    """FOGEN_<NAME>_NO_SIM=OFF builds the simulation drivers too (strict); ON (default)
    leaves out exactly the manifest's simulation group, and keeps <name>_ref_*."""
    require_cmake()
    from fogen.codegen.manifest import Manifest

    manifest = Manifest.read(folders["double"] / f"{NAME}.json")
    every = {f"{NAME}_{f.name}" for f in manifest.functions}
    sim = {f"{NAME}_{f.name}" for f in manifest.functions if f.group == "simulation"}
    assert {f"{NAME}_ref_init", f"{NAME}_ref_step", f"{NAME}_smp_run_ref"} <= every
    defined = {}
    for flag in ("ON", "OFF"):
        build = tmp_path / flag
        configure_and_build(folders["double"], build, f"-DFOGEN_{OPT}_STRICT=ON", f"-DFOGEN_{OPT}_NO_SIM={flag}",
                            f"-DFOGEN_{OPT}_EXAMPLE=OFF")
        nm = subprocess.run(["nm", "--defined-only", str(build / f"lib{NAME}.a")], capture_output=True, text=True,
                            check=True)
        defined[flag] = {line.split()[2] for line in nm.stdout.splitlines()
                         if len(line.split()) == 3 and line.split()[1] == "T"}
    assert defined["OFF"] == every
    assert defined["ON"] == every - sim and f"{NAME}_ref_step" in defined["ON"]


def board_project(tmp_path, folder) -> object:
    """A firmware project around the emitted folder: add_subdirectory, plus the QEMU
    harness (startup, semihosting syscalls, linker script) as the board support the
    example links against."""
    h = qemu.HARNESS_DIR
    top = tmp_path / "firmware"
    top.mkdir()
    (top / "CMakeLists.txt").write_text(f"""cmake_minimum_required(VERSION 3.13)
project(fgt_firmware C ASM)
add_subdirectory({folder} {NAME})
add_library(fgt_board OBJECT {h}/startup.S {h}/syscalls.c {h}/harness.c)
target_include_directories(fgt_board PUBLIC {h})
target_compile_definitions(fgt_board PUBLIC FGT_BARE_METAL=1)
target_link_libraries({NAME}_example PRIVATE fgt_board)
target_link_options({NAME}_example PRIVATE -nostartfiles --specs=nano.specs -u _printf_float
    -T{qemu.LINKER_SCRIPT})
""")
    return top


@pytest.mark.parametrize("precision", ["double", "float"])
def test_cortex_m4_library_and_example_on_qemu(folders, tmp_path, precision):
    """arm-none-eabi with the emitted toolchain file: the library under the strict flags
    and the registry's Cortex-M4F flags; the example, linked against the QEMU harness
    from a firmware project that add_subdirectory()s the folder, runs on QEMU and prints
    what it prints on the host (the same controller; libm may differ in the last bits)."""
    require_cmake()
    require_toolchain()
    folder = folders[precision]
    toolchain = folder / "arm-none-eabi.cmake"
    lib_build = tmp_path / "cm4"
    commands = configure_and_build(folder, lib_build, f"-DCMAKE_TOOLCHAIN_FILE={toolchain}",
                                   f"-DFOGEN_{OPT}_STRICT=ON")
    cmd = command_of(commands, f"{NAME}.c").split()
    assert cmd[0].endswith("arm-none-eabi-gcc")
    assert all(f in cmd for f in (*CORTEX_M4_CPU, *FIRMWARE_CODEGEN, *strict_flags(), f"-D{OPT}_NO_SIM", "-std=c99"))
    assert not (lib_build / f"{NAME}_example").exists()          # cross: no example unless asked

    fw_build = tmp_path / "fw"
    configure_and_build(board_project(tmp_path, folder), fw_build, f"-DCMAKE_TOOLCHAIN_FILE={toolchain}",
                        f"-DFOGEN_{OPT}_STRICT=ON", f"-DFOGEN_{OPT}_EXAMPLE=ON")
    res = qemu.run_qemu(fw_build / NAME / f"{NAME}_example", timeout=120)
    assert res.exit_status == 0, res.stdout + res.stderr
    target = check_example_output(res.stdout)

    host_build = tmp_path / "host"
    configure_and_build(folder, host_build, f"-DFOGEN_{OPT}_STRICT=ON")
    host = subprocess.run([str(host_build / f"{NAME}_example")], capture_output=True, text=True, timeout=60)
    assert host.returncode == 0
    assert target == pytest.approx(check_example_output(host.stdout), rel=1e-4, abs=1e-4)


def test_float_example_needs_no_double_helper_on_the_cortex_m4(folders, tmp_path):
    """Issue 17: the float build's example did its arithmetic (and printf's promotion) in
    double, soft-float __aeabi_d* calls on the Cortex-M4F. Now only the double build's
    example refers to them (which shows the check finds them)."""
    require_toolchain()
    from fogen.toolchain.target import compile_object, undefined_double_helpers

    helpers = {}
    for precision, folder in folders.items():
        obj = compile_object(folder / f"main_{NAME}.c", tmp_path / f"main-{precision}.o", include_dirs=[folder],
                             extra_cflags=strict_flags())
        helpers[precision] = undefined_double_helpers(obj)
    assert helpers["float"] == []
    assert {"__aeabi_dmul", "__aeabi_dadd"} <= set(helpers["double"]), helpers["double"]


@pytest.mark.parametrize("precision", ["double", "float"])
def test_example_for_other_plants(controller_of, tmp_path, precision):
    """The example is generic in the plant: order 1, every deployable modification
    (order 3) and alpha = 1 (the backward-difference differentiator) compile under the
    strict flags (gcc) and run the loop to exit 0."""
    from fogen.toolchain.compilers import STRICT_FLAGS, host_cc
    from support.helpers import ALL_MODIFICATIONS, chain_spec, run, with_modifications
    import dataclasses

    import sympy as sp

    specs = [chain_spec(1), with_modifications(chain_spec(3), name="allmods", **ALL_MODIFICATIONS),
             dataclasses.replace(chain_spec(2, alpha=sp.Integer(1)), name="classical")]
    for spec in specs:
        code = emit(controller_of(spec), precision)
        d = tmp_path / code.name
        d.mkdir()
        for file, text in code.files.items():
            (d / file).write_text(text)
        build = run([host_cc(), *STRICT_FLAGS, "-O2", f"main_{code.name}.c", f"{code.name}.c", "-lm", "-o", "ex"], cwd=d)
        assert build.returncode == 0 and build.stderr == "", build.stderr
        proc = run([d / "ex"], cwd=d, timeout=60)
        assert proc.returncode == 0, proc.stdout
        check_example_output(proc.stdout)


def test_makefile_example_links_libm(folders, tmp_path):
    """The Makefile's <name>_example target builds the example (strict CFLAGS, -lm) and it runs."""
    d = tmp_path / NAME
    shutil.copytree(folders["double"], d)
    res = subprocess.run(["make", "-C", str(d), f"{NAME}_example"], capture_output=True, text=True)
    assert res.returncode == 0 and "warning" not in res.stderr, res.stderr
    proc = subprocess.run([str(d / f"{NAME}_example")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    check_example_output(proc.stdout)
