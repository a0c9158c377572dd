"""The data of the size report (fogen.checks.report): the targets and precisions it
builds, and the frozen records it fills in, `Sections` (text/data/bss of an object),
`FunctionBuild` (one public function's frame, worst-case stack and code in one build),
`TargetBuild` (the object of one target and precision), `StepOps` (floating-point
operations of one controller step) and `SizeReport`, what `build_report` returns and
`format_report` renders.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

TARGETS = ("host", "cortex-m4")
PRECISIONS = ("double", "float")
REAL_BYTES = {"double": 8, "float": 4}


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
