"""fogen: adaptive backstepping controllers for fractional-order
strict-feedback systems (Li, Wen, Zou), generated as C from a YAML spec.

Data flows one way, one module per stage:

    spec.py      YAML text      -> PlantSpec        (validated, exact numbers; expr.py parses)
    model.py     PlantSpec      -> PlantModel       (symbols, sizes, layouts)
    derive.py    PlantModel     -> Controller       (sympy DAG, dag.py: z, alpha, laws, u)
    emit.py      Controller     -> C sources        (casadi_graph.py, cprinter.py, templates/,
                                                     fractional/ for the integrator)
    simulate.py  C sources      -> closed-loop runs (ctypes; reference.py gives D^alpha r)

Checks and studies on top: verify.py (fogen verify), report.py (sizes),
target.py (Cortex-M4 under QEMU), paper.py (the paper's study), show.py.
"""

__version__ = "0.1.0"
