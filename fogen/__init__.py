"""fogen: adaptive backstepping controllers for fractional-order
strict-feedback systems (Li, Wen, Zou), generated as C from a YAML spec.

Data flows one way, one module per stage:

    spec.py      YAML text      -> PlantSpec        (validated, exact numbers)
    model.py     PlantSpec      -> PlantModel       (symbols, sizes, layouts)
    derive.py    PlantModel     -> Controller       (sympy: z, alpha, laws, u)
    emit.py      Controller     -> C sources        (CasADi graph + templates)
    simulate.py  C sources      -> closed-loop runs (ctypes)
"""

__version__ = "0.1.0"
