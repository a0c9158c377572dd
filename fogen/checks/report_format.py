"""The text rendering of a size report (fogen.checks.report): `format_report` prints
the work memory, the object sections, per function the operations, worst-case stack and
code of every build, the controller state, the cost of one step, the external
references, dynamic stacks and the targets skipped (what `fogen build --report` shows).
"""

from __future__ import annotations

from fogen.checks.report_types import PRECISIONS, TARGETS, FunctionBuild, SizeReport

_SHORT = {("host", "double"): "host-d", ("host", "float"): "host-f",
          ("cortex-m4", "double"): "cm4-d", ("cortex-m4", "float"): "cm4-f"}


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
