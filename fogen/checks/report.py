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
"""

from __future__ import annotations

import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from fogen.toolchain import target as tgt
from fogen.toolchain.compilers import host_cc as find_cc
from fogen.design.derive import Controller
from fogen.codegen.emit import EmittedCode
from fogen.codegen.pipeline import Build, BuildOptions
from fogen.codegen.signatures import STRUCTS
from fogen.core.errors import FogenError

TARGETS = ("host", "cortex-m4")
PRECISIONS = ("double", "float")
REAL_BYTES = {"double": 8, "float": 4}

HOST_FLAGS = ("-std=c99", "-O2", "-fstack-usage")
# fogen.toolchain.target.compile_object uses OBJECT_FLAGS (firmware flags, -g -fstack-usage;
# -g adds no allocated bytes).
CM4_FLAGS = tgt.OBJECT_FLAGS
CALLGRAPH_FLAG = "-fcallgraph-info=su"   # gcc >= 10: the call graph, next to the .su

_SHORT = {("host", "double"): "host-d", ("host", "float"): "host-f",
          ("cortex-m4", "double"): "cm4-d", ("cortex-m4", "float"): "cm4-f"}


@dataclass(frozen=True)
class Sections:
    text: int      # code + read-only data (flash)
    data: int      # initialised RAM (also occupies flash)
    bss: int       # zeroed RAM


@dataclass(frozen=True)
class FunctionBuild:
    """One external emitted function in one build."""

    frame: int          # its own stack frame [bytes] (-fstack-usage)
    stack: int          # worst case over the object's own call tree: frame + deepest chain
                        # of emitted callees (wrappers, static parts); libm/libgcc not included
    stack_kind: str     # "static", or "dynamic"/"dynamic,bounded" (VLA, alloca) somewhere in the tree
    code: int           # its own machine code [bytes]


@dataclass(frozen=True)
class TargetBuild:
    """The object of one (target, precision)."""

    target: str
    precision: str
    sections: Sections
    functions: dict[str, FunctionBuild]   # unprefixed name -> numbers
    undefined: tuple[str, ...]            # external references (libm, libgcc helpers)
    calls: dict[str, tuple[str, ...]]     # call graph among the object's own functions (prefixed names)
    static_code: int                      # machine code of static functions (parts not inlined) [bytes]
    object: Path
    command: tuple[str, ...] = field(default=(), repr=False)
    state_bytes: dict[str, int] = field(default_factory=dict)   # "ctrl"/"sim"/"smp" -> sizeof(<name>_<kind>)
    callgraph: bool = True                                      # stacks over the call tree (else own frames)


@dataclass(frozen=True)
class StepOps:
    """Floating-point operations of one controller step (steady state, i.e. every
    sample after the integrator window has filled; the first samples do less)."""

    control_law: int        # one evaluation of <name>_control_law
    input_gain: int         # <name>_input_gain (the |g| >= G_MIN check)
    predict: int            # the integrator's predict (NEST components)
    correct: int            # its correct
    commit: int             # its commit (steady state)
    gain_check: int = 1     # fabs(g) of the |g| >= G_MIN test

    @property
    def integrator(self) -> int:
        return self.predict + self.correct + self.commit

    @property
    def total(self) -> int:
        return self.input_gain + self.gain_check + 2 * self.control_law + self.integrator


@dataclass(frozen=True)
class SizeReport:
    name: str
    functions: tuple[str, ...]              # public functions, unprefixed, in header order (the manifest's)
    ops: dict[str, int]                     # floating-point operations emitted (a wrapper: those it runs)
    work_size: int                          # <NAME>_WORK_SIZE [reals]
    work_bytes: dict[str, int]              # precision -> work_size * sizeof(real)
    builds: dict[tuple[str, str], TargetBuild]    # (target, precision) -> build
    skipped: tuple[str, ...] = ()           # targets that could not be built, with the reason
    step_ops: StepOps | None = None         # None: no controller step emitted (no sampling period)
    firmware: bool = False                  # built with -D<NAME>_NO_SIM

    @property
    def precisions(self) -> tuple[str, ...]:
        return tuple(self.work_bytes)

    def build(self, target: str, precision: str) -> TargetBuild:
        return self.builds[(target, precision)]

    def dynamic_stack(self) -> list[tuple[str, str, str]]:
        """(target, precision, function) of every function whose call tree has a non-static frame."""
        return [(b.target, b.precision, f) for b in self.builds.values()
                for f, fb in b.functions.items() if fb.stack_kind != "static"]


# --------------------------------------------------------------------------
# who calls whom

_CI_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def callgraph_info(ci: Path) -> dict[str, set[str]]:
    """caller -> callees from gcc -fcallgraph-info (VCG); `file.c:name` of a
    static function becomes `name`."""
    graph: dict[str, set[str]] = {}
    for a, b in _CI_EDGE.findall(ci.read_text(errors="replace")):
        graph.setdefault(a.rsplit(":", 1)[-1], set()).add(b.rsplit(":", 1)[-1])
    return graph


def find_cycle(graph: dict[str, set[str]] | dict[str, tuple[str, ...]]) -> list[str] | None:
    """A call cycle (recursion) as [f, g, ..., f], or None."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(f: str) -> list[str] | None:
        state[f] = 1
        path.append(f)
        for g in graph.get(f, ()):
            if state.get(g) == 1:
                return path[path.index(g):] + [g]
            if g not in state and (c := visit(g)):
                return c
        path.pop()
        state[f] = 2
        return None

    for f in list(graph):
        if f not in state and (c := visit(f)):
            return c
    return None


# --------------------------------------------------------------------------
# building


def build_report(source: Controller | EmittedCode, work_dir: Path,
                 precisions: Sequence[str] | None = None,
                 targets: Sequence[str] = TARGETS, firmware: bool = False,
                 emitted: EmittedCode | None = None) -> SizeReport:
    """Compile the emitted C of `source` per (target, precision) and measure it.

    `source` is a Controller (every precision can be emitted; default: the
    spec's precision, then the other one) or an EmittedCode (its own
    precision only). Files go to `work_dir/<target>-<precision>/`.
    firmware: build with -D<NAME>_NO_SIM (no simulation drivers).
    emitted: with a Controller, the code already emitted for one precision (e.g. what
    `fogen build` wrote, with its --history): measured as it is, not emitted again.
    """
    work_dir = Path(work_dir)
    if isinstance(source, EmittedCode):
        codes = {source.precision: source}
        precisions = tuple(precisions or (source.precision,))
        other = [p for p in precisions if p != source.precision]
        if other:
            raise ValueError(f"an EmittedCode has only precision {source.precision!r}; "
                             f"pass the Controller to report {', '.join(other)}")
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


# --------------------------------------------------------------------------
# operations of the integrator and of the step / simulation drivers


def integrator_ops(dim: int, window: int, modes: int, classical: bool = False) -> dict[str, int]:
    """Floating-point operations (+ - * /) per call of each integrator function for
    one instance of `dim` components (templates/fracint.c.j2); commit: steady
    state, the step every node takes once the window has filled (per component:
    the stored modes 2 products and 2 sums each, the four lanes 3 sums, the
    window 2 K, the corrector constant 1)."""
    if classical:      # alpha = 1, trapezoidal PECE (h/2 formed once per call)
        return {"init": 2 * dim + 1, "next_time": 2, "predict": 2 * dim + 1, "correct": 2 * dim + 1,
                "commit": 2 * dim + 1, "beyond_horizon": 0}
    return {"init": 2 * dim, "next_time": 2, "predict": 2 * dim, "correct": 2 * dim,
            "commit": dim * (4 * modes + 2 * window + 4), "beyond_horizon": 0}


def _scheme_ops(code: EmittedCode, instance: str) -> dict[str, int] | None:
    for s in code.manifest.schemes:
        if s.instance == instance:
            return integrator_ops(s.dim, s.window, s.modes, s.alpha == 1.0)
    return None


def step_ops(code: EmittedCode) -> StepOps | None:
    """Operations of one <name>_step (steady state), or None without a step function."""
    fi = _scheme_ops(code, "ctrl")
    if fi is None:
        return None
    graphs = {f.name: f.ops for f in code.functions}
    return StepOps(control_law=graphs["control_law"], input_gain=graphs.get("input_gain", 0),
                   predict=fi["predict"], correct=fi["correct"], commit=fi["commit"])


def driver_ops(code: EmittedCode) -> dict[str, int]:
    """Unprefixed name -> operations per call of the step and of the simulation
    drivers (steady state; sim_run: per node; smp_run: per sample, i.e. SUBSTEPS
    plant nodes and one step); {} when they were not emitted."""
    st = step_ops(code)
    if st is None:
        return {}
    graphs = {f.name: f.ops for f in code.functions}
    nx = code.sizes["NX"]
    out = dict(step=st.total, init=0, ctrl_size=0, last_u=0, estimates=0, last_status=0)
    sim = _scheme_ops(code, "sim")
    rhs = graphs["control_law"] + graphs["plant_rhs"]
    out.update(sim_step=sim["next_time"] + sim["predict"] + sim["correct"] + sim["commit"] + 2 * rhs,
               sim_init=rhs + sim["init"], sim_next_time=sim["next_time"], sim_read=0, sim_size=0, sim_times=0)
    out["sim_run"] = out["sim_step"] + nx          # plus fabs(x_i) of the divergence check
    plant = _scheme_ops(code, "plant")
    node = plant["next_time"] + plant["predict"] + plant["correct"] + plant["commit"] + 2 * graphs["plant_rhs"] + nx
    sample = st.total + graphs["plant_rhs"] + 2 * nx   # the step, f with the new u, the mean
    out.update(smp_run=code.sizes["SUBSTEPS"] * node + sample, smp_init=st.total + graphs["plant_rhs"] + plant["init"],
               smp_read=0, smp_size=0, smp_times=0)
    if "REF_WINDOW" in code.sizes:     # <name>_ref_step (templates/ref.c.j2): the difference, then per mode
        K, M = code.sizes["REF_WINDOW"], code.sizes["REF_MODES"]   # 2 products and 3 sums, per window slot 2
        out.update(ref_init=0, ref_step=2 if M == 0 else 1 + 5 * M + 2 * K, ref_beyond_horizon=0, ref_size=0)
        out["smp_run_ref"] = out["smp_run"] + out["ref_step"]
    return out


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


def _run(cmd: Sequence[str]) -> str:
    try:
        proc = subprocess.run(list(cmd), capture_output=True, text=True, stdin=subprocess.DEVNULL)
    except FileNotFoundError as exc:
        raise FogenError(f"{cmd[0]} not found (needed for the size report)") from exc
    if proc.returncode != 0:
        raise FogenError(f"failed: {' '.join(cmd)}\n{(proc.stdout + proc.stderr).strip()}")
    return proc.stdout


def berkeley_size(tool: str, obj: Path) -> Sections:
    """text/data/bss of an object from `size -B -d` (binutils)."""
    out = _run([tool, "-B", "-d", str(obj)])
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 3 and all(p.isdigit() for p in parts[:3]):
            return Sections(*(int(p) for p in parts[:3]))
    raise FogenError(f"cannot parse `{tool} -B -d {obj}`:\n{out}")


def _nm(tool: str, obj: Path) -> dict[str, tuple[str, int]]:
    """symbol -> (nm type letter, size in bytes; 0 if unknown)."""
    out = _run([tool, "-S", str(obj)])
    symbols: dict[str, tuple[str, int]] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == "U":
            symbols[parts[1]] = ("U", 0)
        elif len(parts) == 4:
            symbols[parts[3]] = (parts[2], int(parts[1], 16))
        elif len(parts) == 3:
            symbols[parts[2]] = (parts[1], 0)
    return symbols


def _su_kinds(su: Path) -> dict[str, str]:
    kinds = {}
    for line in su.read_text(errors="replace").splitlines():
        fields = line.split("\t")
        if len(fields) >= 3:
            kinds[fields[0].rsplit(":", 1)[-1]] = fields[2].strip()
    return kinds


# --------------------------------------------------------------------------
# rendering


def format_report(report: SizeReport) -> str:
    keys = [k for k in ((t, p) for t in TARGETS for p in PRECISIONS) if k in report.builds]
    prefix = report.name
    kind = f" (firmware: -D{prefix.upper()}_NO_SIM)" if report.firmware else ""
    lines = [f"fogen size report: {prefix} ({len(report.functions)} public functions){kind}", ""]

    work = ", ".join(f"{b} B {p}" for p, b in report.work_bytes.items())
    lines.append(f"work memory: {prefix.upper()}_WORK_SIZE = {report.work_size} reals = {work}"
                 " (caller-owned, one buffer serves every function)")
    lines.append("")

    lines.append("object sections [bytes]  (text includes read-only data)")
    lines.append(f"  {'build':<18} {'text':>7} {'data':>6} {'bss':>6}")
    for k in keys:
        s = report.builds[k].sections
        lines.append(f"  {k[0] + ' ' + k[1]:<18} {s.text:>7} {s.data:>6} {s.bss:>6}")
    lines.append("")

    width = max([len(f"{prefix}_{f}") for f in report.functions] + [8])
    cols = [_SHORT[k] for k in keys]
    head = f"  {'function':<{width}} {'ops':>6}"
    if keys:
        head += "   stack: " + " ".join(f"{c:>7}" for c in cols)
        head += "   code: " + " ".join(f"{c:>7}" for c in cols)
    lines.append("per function: ops = floating-point operations (smp_run: per sample); stack = worst case over")
    lines.append("the emitted call tree [bytes] (-fstack-usage; libm/libgcc not included); code = machine code")
    lines.append("[bytes]" + ("" if all(report.builds[k].callgraph for k in keys) else
                             "; NOTE: a compiler without -fcallgraph-info: own frames only"))
    lines.append(head)
    for f in report.functions:
        row = f"  {prefix + '_' + f:<{width}} {report.ops[f]:>6}"
        if keys:
            row += "          " + " ".join(f"{_stack_cell(report.builds[k].functions[f]):>7}" for k in keys)
            row += "         " + " ".join(f"{report.builds[k].functions[f].code:>7}" for k in keys)
        lines.append(row)
    if keys and any(report.builds[k].static_code for k in keys):
        row = f"  {'(static functions)':<{width}} {'':>6}          " + " ".join(f"{'':>7}" for _ in keys)
        row += "         " + " ".join(f"{report.builds[k].static_code:>7}" for k in keys)
        lines.append(row)
    lines.append("")

    states = [k for k in keys if report.builds[k].state_bytes]
    if states:
        kinds = list(report.builds[states[0]].state_bytes)
        lines.append("controller state [bytes]  (sizeof: integrator history, estimates, last u, work;"
                     " all of the controller's memory)")
        lines.append(f"  {'build':<18} " + " ".join(f"{f'{prefix}_{k}':>{len(prefix) + 6}}" for k in kinds))
        for k in states:
            sb = report.builds[k].state_bytes
            lines.append(f"  {k[0] + ' ' + k[1]:<18} "
                         + " ".join(f"{sb.get(kind, 0):>{len(prefix) + 6}}" for kind in kinds))
        lines.append("")
    if report.step_ops is not None:
        s = report.step_ops
        lines.append(f"{prefix}_step: {s.total} floating-point operations per sample (steady state) ="
                     f" input_gain {s.input_gain} + |g| {s.gain_check} + 2 x control_law {s.control_law}"
                     f" + integrator {s.integrator} (predict {s.predict}, correct {s.correct},"
                     f" commit {s.commit})")
        if keys and "step" in report.functions:
            lines.append(f"  worst-case stack of {prefix}_step [bytes]: "
                         + ", ".join(f"{_SHORT[k]} {_stack_cell(report.builds[k].functions['step'])}"
                                     for k in keys)
                         + " (libm/libgcc not included)")
        lines.append("")

    if keys:
        lines.append("external references")
        for k in keys:
            refs = " ".join(report.builds[k].undefined) or "(none)"
            lines.append(f"  {_SHORT[k]:<6} {refs}")
    dyn = report.dynamic_stack()
    if dyn:
        lines.append("")
        lines.append("* DYNAMIC stack (a frame in the call tree is not fixed at compile time): "
                     + ", ".join(f"{prefix}_{f} ({t} {p})" for t, p, f in dyn))
    for s in report.skipped:
        lines.append(f"skipped {s}")
    return "\n".join(lines) + "\n"


def _stack_cell(fb: FunctionBuild) -> str:
    return str(fb.stack) if fb.stack_kind == "static" else f"{fb.stack}*"
