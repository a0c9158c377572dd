"""The Cortex-M4F cross build and QEMU harness (fogen.toolchain.target).

Tests marked ``target`` need arm-none-eabi-gcc and qemu-system-arm; they
skip without them, unless FOGEN_REQUIRE_TARGET=1 (CI), where a missing
toolchain fails. The parsing helpers are tested everywhere.
"""

from __future__ import annotations

import struct
import textwrap
from pathlib import Path

import pytest

from support import qemu as target
from support.helpers import c_source, require_toolchain







def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")
    return path


# --------------------------------------------------------------------------
# (a) target arithmetic equals host arithmetic

LIBM_ULPS = 4


@pytest.mark.target
def test_target_float_matches_host(tmp_path):
    require_toolchain()
    src = write(tmp_path / "float_ops.c", c_source("float_ops.c"))
    elf = target.cross_compile([src], [], tmp_path / "float_ops.elf")
    exe = target.host_compile([src], [], tmp_path / "float_ops_host")

    on_target = target.run_qemu(elf, timeout=20)
    on_host = target.run_host(exe, timeout=20)
    assert on_target.exit_status == 0, on_target.stderr
    assert on_host.exit_status == 0, on_host.stderr

    tv = target.parse_values(on_target.stdout)
    hv = target.parse_values(on_host.stdout)
    assert 0 < tv.pop("stack_high_water").value < tv.pop("stack_size").value
    assert tv.keys() == hv.keys()
    assert len(tv) == 30

    for name in tv:
        t, h = tv[name], hv[name]
        assert t.kind == h.kind, name
        if name.startswith("lib_"):
            assert target.ulp_distance(t, h) <= LIBM_ULPS, (name, t, h)
        else:
            assert t.bits == h.bits, (name, hex(t.bits), hex(h.bits))
    # the subnormal really is one (and not flushed to zero)
    assert 0 < tv["subnormal_f"].bits < 0x00800000
    assert 0 < tv["subnormal_d"].bits < 0x0010000000000000


# --------------------------------------------------------------------------
# (b) exit status travels to the host

@pytest.mark.target
@pytest.mark.parametrize(
    "mode, status",
    [(0, 0), (1, 7), (2, 42), (3, target.EXIT_ABORT), (4, target.EXIT_FAULT)],
    ids=["return0", "return7", "exit42", "abort", "fault"],
)
def test_exit_status(tmp_path, mode, status):
    require_toolchain()
    src = write(tmp_path / "exit.c", c_source("exit.c"))
    elf = target.cross_compile([src], [], tmp_path / "exit.elf", defines={"MODE": str(mode)})
    result = target.run_qemu(elf, timeout=20)
    assert result.exit_status == status, (result.stdout, result.stderr)
    assert result.ok == (status == 0)
    if mode <= 2:  # exit paths flush stdio; abort and faults do not
        assert result.stdout == "partial line, no newline"
    if mode == 3:
        assert "FGT SIGNAL 006" in result.stderr
    if mode == 4:
        assert "FGT FAULT HardFault" in result.stderr


@pytest.mark.target
def test_hung_program_is_killed(tmp_path):
    require_toolchain()
    src = write(
        tmp_path / "hang.c",
        r"""
        #include <stdio.h>
        int main(void) { puts("started"); for (;;) { } }
        """,
    )
    elf = target.cross_compile([src], [], tmp_path / "hang.elf")
    with pytest.raises(target.QemuTimeout) as info:
        target.run_qemu(elf, timeout=1.0)
    assert "started" in info.value.stdout


@pytest.mark.target
def test_compile_error_shows_compiler_output(tmp_path):
    require_toolchain()
    src = write(tmp_path / "broken.c", "int main(void) { return undeclared_name; }\n")
    with pytest.raises(target.CompileError) as info:
        target.cross_compile([src], [], tmp_path / "broken.elf")
    assert "undeclared_name" in str(info.value)
    assert "broken.c" in str(info.value)


# --------------------------------------------------------------------------
# (c) the double-helper checker


@pytest.mark.target
def test_double_helper_checker(tmp_path):
    require_toolchain()
    clean = write(
        tmp_path / "clean.c",
        r"""
        #include <math.h>
        float clean(float x, float y)
        {
            float s = sqrtf(x * x + y * y);
            return s > 1.0f ? s * 0.5f : fabsf(x) - 2.0f * y;
        }
        """,
    )
    dirty = write(
        tmp_path / "dirty.c",
        r"""
        float tenth(float x) { return x * 0.1; }       /* 0.1 is a double */
        int less(double a, double b) { return a < b; }
        """,
    )
    clean_o = target.compile_object(
        clean, tmp_path / "clean.o", extra_cflags=["-Wdouble-promotion", "-Werror"]
    )
    dirty_o = target.compile_object(dirty, tmp_path / "dirty.o")

    assert target.undefined_double_helpers(clean_o) == []
    found = target.undefined_double_helpers(dirty_o)
    assert {"__aeabi_f2d", "__aeabi_dmul", "__aeabi_d2f", "__aeabi_dcmplt"} <= set(found)


# --------------------------------------------------------------------------
# (d) size and stack reports

@pytest.mark.target
def test_size_and_stack_reports(tmp_path):
    require_toolchain()
    known = write(tmp_path / "known.c", c_source("known_object.c"))
    obj = target.compile_object(known, tmp_path / "obj" / "known.o")
    su = obj.with_suffix(".su")
    assert su.is_file()

    size = target.size_report(obj)
    assert size["data"] == 16
    assert size["bss"] == 32
    assert 0 < size["text"] < 1024
    assert size["total"] == size["text"] + size["data"] + size["bss"]

    stack = target.stack_usage(su)
    assert set(stack) == {"leaf", "deep"}
    assert 256 <= stack["deep"] <= 512
    assert 0 <= stack["leaf"] <= 16
    assert target.dynamic_stack_functions(su) == []

    # linked program: reports cover harness + sources; runtime agrees
    main = write(tmp_path / "main.c", c_source("known_main.c"))
    elf = target.cross_compile([main, known], [], tmp_path / "known.elf", stack_size=8192)
    elf_size = target.size_report(elf)
    assert elf_size["text"] > size["text"]
    assert elf_size["data"] >= 16 and elf_size["bss"] >= 32
    all_stack = target.stack_usage(target.build_dir_for(elf))
    assert {"main", "deep", "leaf", "_write", "fgt_fault_report"} <= set(all_stack)
    assert all_stack["deep"] == stack["deep"]

    result = target.run_qemu(elf, timeout=20)
    assert result.exit_status == 0, result.stderr
    values = target.parse_values(result.stdout)
    assert values["deep"].value == 12  # buf[5] = 10, table[1] = 2, scratch[6] = 0
    assert values["leaf"].value == 16
    assert stack["deep"] <= values["stack_high_water"].value < 8192


# --------------------------------------------------------------------------
# helpers that need no toolchain


def test_parse_values_and_ulps():
    one = struct.unpack("<Q", struct.pack("<d", 1.0))[0]
    text = (
        "noise\n"
        f"FGT a f64 {one:016x} 1\n"
        f"FGT b f64 {one + 3:016x} 1.0000000000000007\n"
        "FGT c f32 3f800000 1\n"
        "FGT d f32 bf800000 -1\n"
        "FGT n int -12\n"
        "FGT z f32 80000000 -0\n"
        "FGT y f32 00000000 0\n"
    )
    v = target.parse_values(text)
    assert v["a"].value == 1.0 and v["c"].value == 1.0 and v["d"].value == -1.0
    assert v["n"] == target.Value("int", -12, -12)
    assert target.ulp_distance(v["a"], v["b"]) == 3
    assert target.ulp_distance(v["z"], v["y"]) == 0
    assert target.ulp_distance(v["c"], v["d"]) == 2 * 0x3F800000
    with pytest.raises(ValueError):
        target.ulp_distance(v["a"], v["c"])
    with pytest.raises(ValueError):
        target.parse_values("FGT a int 1\nFGT a int 2\n")


def test_missing_toolchain_skips_or_fails(monkeypatch):
    monkeypatch.setattr(target, "missing_tools", lambda: ["qemu-system-arm"])
    monkeypatch.delenv("FOGEN_REQUIRE_TARGET", raising=False)
    with pytest.raises(pytest.skip.Exception, match="install-ci-deps.sh"):
        require_toolchain()
    monkeypatch.setenv("FOGEN_REQUIRE_TARGET", "1")
    with pytest.raises(pytest.fail.Exception, match="FOGEN_REQUIRE_TARGET"):
        require_toolchain()


def test_harness_files_present():
    for name in (*target.HARNESS_SOURCES, "mps2_an386.ld", "fogen_target.h", "semihost.h"):
        assert (target.HARNESS_DIR / name).is_file(), name
