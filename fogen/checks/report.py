"""Size report of the emitted C: code, data, stack and work memory.

`build_report` compiles the emitted `<name>.c` of a controller for the host
(`cc -O2`) and for a Cortex-M4F (`arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb
-mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os -ffp-contract=off`, the flags of
fogen/toolchain/compilers.py), in double and in float, each with `-fstack-usage`, and
reads back

    sections    .text/.data/.bss of the object (Berkeley `size`: text
                includes read-only data such as the literal pools);
    stack       worst case of each public function over the object's own
                call tree (wrappers -> control_law -> static parts, step ->
                integrator): frames from the .su file, edges from gcc
                `-fcallgraph-info` (a compiler without it: own frames only,
                `TargetBuild.callgraph` False), qualifier "static" unless some
                frame allocates at run time. Callees outside the object (libm;
                on the Cortex-M4 the soft-double helpers `__aeabi_d*`) are not
                included: the QEMU tests measure them (tests/test_embedded.py; <name>_init
                and <name>_step: tests/test_embedded_step.py);
    code        each public function's machine code in bytes (`nm -S`);
                static functions gcc did not inline (parts, the integrator)
                are summed apart (`TargetBuild.static_code`: several functions may
                share them);
    undefined   the object's external references (libm, libgcc helpers);
    work        `<NAME>_WORK_SIZE * sizeof(real)`: the scratch memory the
                caller passes to every function (one buffer serves all);
    ops         floating-point operations emitted per function
                (GraphFunction.ops; a wrapper counts the graph it runs; the
                step and the drivers: from the manifest's schemes, see
                `integrator_ops` and `StepOps`; smp_run: per sample);
    state       `sizeof(<name>_ctrl)`, `_sim` and `_smp` per build, read
                back from a probe object (`char p[sizeof(<name>_ctrl)];` at file
                scope, so also a check that the size is a compile-time constant);
    step        ops per controller step = input_gain + 1 (|g|) + 2 x control_law
                (prediction and correction evaluation, PECE) + integrator
                (predict + correct + commit), steady state: the most any sample
                costs (the first samples, before the window has filled, do less;
                <name>_sim_step's one-off fold of the graded start-up costs more).

The public functions, sizes and schemes come from the build's manifest
(`<name>.json`), never from parsing the C. `firmware=True` compiles with
-D<NAME>_NO_SIM (the simulation drivers left out, as the Makefile's
cortex-m4 target does). `format_report` renders it as text tables;
`fogen build --report` prints it.
A missing cross compiler drops the Cortex-M4 rows (see `SizeReport.skipped`)
instead of failing: the host numbers are still useful.
The records live in fogen/checks/report_types.py, the readers of the compiled objects
(sections, symbols, stack qualifiers, call graph) in report_objects.py, the operation
counts in report_ops.py and the rendering in report_format.py; this module compiles the
targets and puts the report together (every name of the report is importable from here).
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

from fogen.checks.report_format import format_report  # noqa: F401  (re-exported)
from fogen.checks.report_objects import _nm, _run, _su_kinds, berkeley_size, callgraph_info, find_cycle
from fogen.checks.report_ops import driver_ops, integrator_ops, step_ops  # noqa: F401  (integrator_ops re-exported)
from fogen.checks.report_types import (  # noqa: F401  (all re-exported)
    PRECISIONS,
    REAL_BYTES,
    TARGETS,
    FunctionBuild,
    Sections,
    SizeReport,
    StepOps,
    TargetBuild,
)
from fogen.toolchain import target as tgt
from fogen.toolchain.compilers import host_cc as find_cc
from fogen.design.derive import Derivation
from fogen.codegen.emit import EmittedCode
from fogen.codegen.pipeline import Build, BuildOptions
from fogen.codegen.signatures import STRUCTS
from fogen.core.errors import FogenError

HOST_FLAGS = ("-std=c99", "-O2", "-fstack-usage")
# fogen.toolchain.target.compile_object uses OBJECT_FLAGS (firmware flags, -g -fstack-usage;
# -g adds no allocated bytes).
CM4_FLAGS = tgt.OBJECT_FLAGS
CALLGRAPH_FLAG = "-fcallgraph-info=su"   # gcc >= 10: the call graph, next to the .su


# --------------------------------------------------------------------------
# building


def build_report(source: Derivation | EmittedCode, work_dir: Path,
                 precisions: Sequence[str] | None = None,
                 targets: Sequence[str] = TARGETS, firmware: bool = False,
                 emitted: EmittedCode | None = None) -> SizeReport:
    """Compile the emitted C of `source` per (target, precision) and measure it.

    `source` is a Derivation (every precision can be emitted; default: the
    spec's precision, then the other one) or an EmittedCode (its own
    precision only). Files go to `work_dir/<target>-<precision>/`.
    firmware: build with -D<NAME>_NO_SIM (no simulation drivers).
    emitted: with a Derivation, the code already emitted for one precision (e.g. what
    `fogen build` wrote, with its --history): measured as it is, not emitted again.
    """
    work_dir = Path(work_dir)
    if isinstance(source, EmittedCode):
        codes = {source.precision: source}
        precisions = tuple(precisions or (source.precision,))
        other = [p for p in precisions if p != source.precision]
        if other:
            raise ValueError(f"an EmittedCode has only precision {source.precision!r}; "
                             f"pass the Derivation to report {', '.join(other)}")
    else:
        own = source.model.precision
        precisions = tuple(precisions or (own, *(p for p in PRECISIONS if p != own)))
        for p in precisions:
            if p not in PRECISIONS:
                raise ValueError(f"unknown precision {p!r}")
        codes = {p: emitted if emitted is not None and emitted.precision == p else
                 Build(None, BuildOptions(precision=p), derivation=source).code
                 for p in precisions}
    for t in targets:
        if t not in TARGETS:
            raise ValueError(f"unknown target {t!r} (one of {', '.join(TARGETS)})")

    first = codes[precisions[0]]
    skipped: list[str] = []
    if "cortex-m4" in targets:
        missing = [t for t in (tgt.CROSS_CC, tgt.CROSS_NM, tgt.CROSS_SIZE) if shutil.which(t) is None]
        if missing:
            skipped.append(f"cortex-m4: {', '.join(missing)} not installed ({tgt.INSTALL_HINT})")
            targets = [t for t in targets if t != "cortex-m4"]

    builds: dict[tuple[str, str], TargetBuild] = {}
    for p in precisions:
        code = codes[p]
        for t in targets:
            d = work_dir / f"{t}-{p}"
            d.mkdir(parents=True, exist_ok=True)
            for fname, text in code.files.items():
                (d / fname).write_text(text)
            builds[(t, p)] = _build(code, t, d, firmware)

    names = public_functions(first, firmware)
    graph_ops = {f.name: f.ops for f in first.functions}
    graph_ops.update(control=graph_ops["control_law"], adaptive_law=graph_ops["control_law"])
    graph_ops.update(driver_ops(first))
    return SizeReport(
        name=first.name,
        functions=names,
        ops={f: graph_ops.get(f, 0) for f in names},
        work_size=first.sizes["WORK_SIZE"],
        work_bytes={p: codes[p].sizes["WORK_SIZE"] * REAL_BYTES[p] for p in precisions},
        builds=builds,
        skipped=tuple(skipped),
        step_ops=step_ops(first),
        firmware=firmware,
    )


def public_functions(code: EmittedCode, firmware: bool = False) -> tuple[str, ...]:
    """The public functions of a build (unprefixed, header order), from its manifest;
    firmware: without the simulation group (left out by <NAME>_NO_SIM)."""
    return tuple(f.name for f in code.manifest.functions if not (firmware and f.group == "simulation"))


def _build(code: EmittedCode, target: str, d: Path, firmware: bool = False) -> TargetBuild:
    prefix = code.name
    src = d / f"{prefix}.c"
    obj = d / f"{prefix}.o"
    su, ci = obj.with_suffix(".su"), obj.with_suffix(".ci")
    su.unlink(missing_ok=True)
    ci.unlink(missing_ok=True)
    defines = [f"-D{prefix.upper()}_NO_SIM"] if firmware else []
    if target == "host":
        plain = [find_cc(), *HOST_FLAGS, *defines, "-c", str(src), "-o", str(obj)]
        cmd = [*plain[:-4], CALLGRAPH_FLAG, *plain[-4:]]
        try:
            _run(cmd)
        except FogenError:          # not gcc (no -fcallgraph-info): own frames only
            cmd = plain
            _run(cmd)
        nm, size = "nm", "size"
    else:
        cmd = [tgt.CROSS_CC, *CM4_FLAGS, *tgt.SOURCE_CFLAGS, *defines, CALLGRAPH_FLAG, "-c", str(src), "-o", str(obj)]
        tgt.compile_object(src, obj, extra_cflags=[*defines, CALLGRAPH_FLAG])
        nm, size = tgt.CROSS_NM, tgt.CROSS_SIZE
    if not su.exists():
        raise FogenError(f"{cmd[0]} wrote no stack-usage file {su}")
    frames = tgt.stack_usage(su)
    kinds = _su_kinds(su)
    symbols = _nm(nm, obj)
    graph = ci.exists()
    if graph:
        raw = callgraph_info(ci)
        calls = {f: tuple(sorted(g for g in raw.get(f, ()) if g in frames)) for f in frames}
    else:
        calls = {f: () for f in frames}
    if cycle := find_cycle(calls):
        raise FogenError(f"{src}: recursion {' -> '.join(cycle)}")

    def worst(f: str) -> tuple[int, bool]:
        deep = [worst(g) for g in calls.get(f, ())]
        return (frames[f] + max((s for s, _ in deep), default=0),
                kinds.get(f, "static") == "static" and all(ok for _, ok in deep))

    functions = {}
    for name in public_functions(code, firmware):
        f = f"{prefix}_{name}"
        if f not in frames:
            raise FogenError(f"{su}: no stack usage for {f}")
        stack, ok = worst(f)
        functions[name] = FunctionBuild(frame=frames[f], stack=stack, stack_kind="static" if ok else "dynamic",
                                        code=symbols.get(f, ("?", 0))[1])
    static_code = sum(size_ for n, (kind, size_) in symbols.items() if kind == "t" and n.startswith(prefix + "_"))
    undefined = tuple(sorted(n for n, (kind, _) in symbols.items() if kind == "U"))
    return TargetBuild(target, code.precision, berkeley_size(size, obj), functions, undefined,
                 calls, static_code, obj, tuple(cmd), state_sizes(code, target, d, firmware), graph)


def state_sizes(code: EmittedCode, target: str, d: Path, firmware: bool = False) -> dict[str, int]:
    """sizeof of each struct of the build's API (<name>_ctrl, _sim, _smp; from the
    manifest's signatures) in bytes for `target`, from a probe object holding
    `char <name>_probe_ctrl[sizeof(<name>_ctrl)];` at file scope (compiled with
    -Wvla -Werror: it only builds when the size is a compile-time constant); the
    symbol sizes come from nm. {} without the step code."""
    prefix = code.name
    kinds = list(dict.fromkeys(p.kind for f in code.manifest.functions
                               if not (firmware and f.group == "simulation")
                               for p in f.params if p.kind in STRUCTS))
    if not kinds:
        return {}
    src = d / f"{prefix}_state_probe.c"
    obj = src.with_suffix(".o")
    src.write_text(f'#include "{prefix}.h"\n' + "".join(
        f"char {prefix}_probe_{k}[sizeof({prefix}_{k})];\n" for k in kinds))
    flags = ["-Wvla", "-Werror", "-fno-common", *([f"-D{prefix.upper()}_NO_SIM"] if firmware else [])]
    if target == "host":
        _run([find_cc(), "-std=c99", *flags, f"-I{d}", "-c", str(src), "-o", str(obj)])
        nm = "nm"
    else:
        tgt.compile_object(src, obj, include_dirs=[d], extra_cflags=flags)
        nm = tgt.CROSS_NM
    symbols = _nm(nm, obj)
    return {k: symbols[f"{prefix}_probe_{k}"][1] for k in kinds}
