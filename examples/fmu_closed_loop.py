#!/usr/bin/env python3
"""The closed loop of two FMUs, stepped by FMPy, against `fogen simulate --mode sampled`.

    python examples/fmu_closed_loop.py [SPEC] [--fmi 2|3] [-o out/fmu_closed_loop]

exports the controller and the plant of SPEC (default examples/paper_second_order_sampled.yaml)
as co-simulation FMUs (fogen.export_fmu(..., plant=True)), runs them as a master would (at each
t_k = k h: the plant's x into the controller, doStep of the controller, its u into the plant,
doStep of the plant: docs/fmu.md#the-one-step-convention), and plots x1 and u against fogen's
sampled simulation of the same spec (OUT/fmu_closed_loop.png). Needs fogen[fmu] (fmpy).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

import fogen

HERE = Path(__file__).resolve().parent


def open_fmu(path: Path):
    """(instance, value references by name, step h, get, set) of an FMU in step mode."""
    md = read_model_description(str(path))
    fmi2 = md.fmiVersion == "2.0"
    fmu = (FMU2Slave if fmi2 else FMU3Slave)(guid=md.guid, unzipDirectory=extract(str(path)),
                                             modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    if fmi2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    refs = {v.name: v.valueReference for v in md.modelVariables}
    get = fmu.getReal if fmi2 else fmu.getFloat64
    put = fmu.setReal if fmi2 else fmu.setFloat64
    return fmu, refs, float(md.defaultExperiment.stepSize), get, put


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", nargs="?", default=str(HERE / "paper_second_order_sampled.yaml"))
    ap.add_argument("--fmi", type=int, choices=(2, 3), default=2)
    ap.add_argument("-o", "--output", default="out/fmu_closed_loop")
    args = ap.parse_args()
    out = Path(args.output)
    controller, plant = fogen.export_fmu(args.spec, out, fmi=args.fmi, plant=True)
    reference = fogen.simulate(args.spec, mode="sampled")          # rows at the samples t = k h
    r, dr = reference.r, reference.dr

    ctrl, cref, h, cget, cset = open_fmu(controller.path)
    plnt, pref, _, pget, pset = open_fmu(plant.path)
    states = sorted(name for name in pref if name.startswith("x["))
    xs, us = [], []
    for k in range(len(reference.t)):
        x = list(pget([pref[s] for s in states]))                # x(t_k)
        cset([cref[s] for s in states] + [cref["r"], cref["dr"]], x + [r[k], dr[k]])
        ctrl.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        u = cget([cref["u"]])[0]                                   # u_k, held on [t_k, t_k + h)
        pset([pref["u"]], [u])
        plnt.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        xs.append(x)
        us.append(u)
    for fmu in (ctrl, plnt):
        fmu.terminate()
        fmu.freeInstance()
    xs, us = np.array(xs), np.array(us)
    print(f"{len(us)} samples of h = {h:g} s: max |x - x_simulate| = {np.max(np.abs(xs - reference.x)):.2e}, "
          f"max |u - u_simulate| = {np.max(np.abs(us - reference.u)):.2e}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_x, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    ax_x.plot(reference.t, xs[:, 0], label="x1: controller FMU + plant FMU (FMPy)")
    ax_x.plot(reference.t, reference.x[:, 0], "--", label="x1: fogen simulate --mode sampled")
    ax_x.plot(reference.t, r, ":", label="r")
    ax_u.step(reference.t, us, where="post", label="u (FMUs)")
    ax_u.step(reference.t, reference.u, "--", where="post", label="u (fogen simulate)")
    ax_u.set_xlabel("t [s]")
    for ax in (ax_x, ax_u):
        ax.legend(loc="upper right")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{controller.interface.name}: FMI {args.fmi}.0 co-simulation")
    fig.tight_layout()
    path = out / "fmu_closed_loop.png"
    fig.savefig(path, dpi=110)
    print(f"wrote {controller.path}, {plant.path}, {path}")


if __name__ == "__main__":
    main()
