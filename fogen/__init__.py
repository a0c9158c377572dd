"""fogen: adaptive backstepping controllers for fractional-order
strict-feedback systems (Li, Wen, Zou), generated as C from a YAML spec.

Python API (fogen/api.py; stable names):

    load_spec(path | dict) -> PlantSpec
    example_path(name) -> Path                            (a bundled example, from any folder)
    build(spec, out=None, precision=None) -> Build        (.controller() -> Controller)
    simulate(spec, t_end=None, ...) -> Result             (.t, .x, .u, .z, .estimates, .to_pandas(), .plot())
    verify(spec, points=100, seed=1) -> VerifyReport     (.passed, .warned, .checks: fogen verify's checks)
    export_fmu(spec, out, fmi=2, plant=False, ...)         FMI co-simulation FMUs (docs/fmu.md)

Data flows one way, one module per stage:

    spec.py      YAML text      -> PlantSpec        (validated, exact numbers; expr.py parses)
    model.py     PlantSpec      -> PlantModel       (symbols, sizes, layouts)
    derive.py    PlantModel     -> Derivation       (sympy DAG, dag.py: z, alpha, laws, u)
    emit.py      Derivation     -> C sources        (casadi_graph.py, cprinter.py, context.py,
                                                     integrator_c.py, differentiator_c.py; templates/)
    simulate.py  C sources      -> closed-loop runs (ctypes; the emitted <name>_ref_step or the
                                                     closed form gives D^alpha r)

Checks and studies on top: checks/verify.py (fogen verify; closed_loop.py, sampled_check.py),
checks/report.py (sizes), toolchain/target.py (Cortex-M4 under QEMU), study/paper.py (the
paper's study), design/show.py.
"""

__version__ = "0.1.0"

#: the API, imported on first use (`import fogen` stays cheap: the CLI needs only the version)
_API = ("load_spec", "build", "simulate", "verify", "export_fmu", "example_path", "Build", "Controller",
        "ControllerStepError", "Result")
__all__ = ["__version__", *_API, "FogenError", "SpecError"]


def __getattr__(name: str):
    if name in _API:
        from fogen import api

        return getattr(api, name)
    if name in ("FogenError", "SpecError"):
        from fogen.core import errors

        return getattr(errors, name)
    raise AttributeError(f"module 'fogen' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
