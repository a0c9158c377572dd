"""Robustness sweeps and gain tuning over a plant spec (`fogen sweep`, `fogen tune`).

    config.py     SWEEP.yaml / SPACE.yaml -> SweepConfig / SpaceConfig (schema in its docstring)
    quantities.py the quantities a case may set, and how they enter a PlantSpec
    sampling.py   grid | random | lhs from a seed
    cases.py      Case: frozen values + sha256 of their canonical JSON
    evaluate.py   Evaluator(spec).run(case) -> Row (the swappable part)
    executors.py  inline, process pool, Dask (LocalCluster or an existing scheduler)
    results.py    Parquet rows keyed by case hash; resume
    plots.py      histograms, metric vs parameter, heat maps, summary.md
    run.py        the sweep driver;  tune.py  optuna TPE over design gains
    progress.py   progress line with ETA;  worker_init.py  one BLAS thread per worker
    command.py    the `fogen sweep` / `fogen tune` commands (called lazily by fogen/cli/commands.py)

User guide: docs/sweep.md.

Needs the `sweep` extra (dask, distributed, optuna, pyarrow); importing this package
does not import them.
"""
