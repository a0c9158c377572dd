"""Export a build as FMI co-simulation FMUs (docs/fmu.md).

    check_request(model, source, fmi=2, dr="exact", plant=False)     before any work: FogenError
    check_targets(out_dir, name, plant=False, force=False)            the files in the way
    export(ctrl, code, out_dir, fmi=2, dr="exact", plant=False, force=False) -> list[ExportedFmu]

writes out_dir/<name>.fmu (the controller) and with `plant` out_dir/<name>_plant.fmu,
all or none: each archive is built in memory, written to a temporary file beside its
target and renamed into place once every one is ready. An existing file in the way
that is not an FMU fogen wrote is refused unless `force`.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fogen.codegen.emit import EmittedCode
from fogen.codegen.output import ForeignFileError
from fogen.core.errors import FogenError, echo
from fogen.core.files import replace_together
from fogen.design.derive import Derivation
from fogen.design.model import PlantModel
from fogen.fmu.interface import (
    Interface,
    controller_interface,
    exporter_fingerprint,
    identifier,
    plant_interface,
)
from fogen.fmu.package import archive, compile_binary, platform_folder
from fogen.fmu.sources import TEMPLATES, FmuFiles, render, template_dir

FMI_VERSIONS = (2, 3)
KINDS = ("controller", "plant")            # what an export writes, in this order
DR_MODES = ("exact", "on-target")


@dataclass(frozen=True)
class ExportedFmu:
    path: Path
    interface: Interface
    size: int                      # bytes of the .fmu

    @property
    def token(self) -> str:
        return self.interface.token


def check_request(model: PlantModel, source: str, fmi: int = 2, dr: str = "exact", plant: bool = False) -> None:
    """What makes an export impossible, found before the derivation (FogenError, exit 2)."""
    if fmi not in FMI_VERSIONS:
        raise FogenError(f"FMI version {echo(fmi)}: fogen exports FMI 2 or 3")
    if dr not in DR_MODES:
        raise FogenError(f"dr {echo(dr)}: one of {', '.join(DR_MODES)}")
    if model.h is None:
        raise FogenError(f"{echo(source, 200)}: integrator.h / simulation.h: the spec gives no sampling period, "
                         "and an FMU steps the controller every h")
    if plant and model.simulation is None:
        raise FogenError(f"{echo(source, 200)}: simulation: no `simulation` section (theta, x0, d): the plant "
                         "FMU (--plant) needs it")
    platform_folder(fmi)


def check_targets(out_dir: str | os.PathLike, name: str, plant: bool = False, force: bool = False) -> list[Path]:
    """The files an export of spec `name` writes: out_dir/<name>.fmu (and <name>_plant.fmu).
    One that exists and is not an FMU fogen wrote is refused unless `force` (exit 2)."""
    out_dir = Path(out_dir)
    targets = [out_dir / f"{identifier(name, kind)}.fmu" for kind in KINDS[:1 + plant]]
    foreign = [t.name for t in targets if os.path.lexists(t) and not written_by_fogen(t)]
    if foreign and not force:
        raise ForeignFileError(f"{echo(os.fspath(out_dir), 120)}: {', '.join(foreign)} not written by fogen "
                               "(not an FMU with generationTool fogen): refusing to replace; move it away or "
                               "pass --force")
    return targets


def fingerprint() -> str:
    """Of the exporter itself (this package's sources and its templates): part of the token."""
    here = Path(__file__).resolve().parent
    texts = [p.read_bytes() for p in sorted(here.glob("*.py"))]
    texts += [(template_dir() / t).read_bytes() for t in TEMPLATES]
    return exporter_fingerprint(texts)


def interfaces(ctrl: Derivation, code: EmittedCode, fmi: int = 2, dr: str = "exact",
               plant: bool = False) -> list[Interface]:
    """The Interface of each FMU an export writes (controller first)."""
    sim = ctrl.model.simulation
    fp = fingerprint()
    out = [controller_interface(code.manifest, sim, fmi, dr == "on-target", fp)]
    if plant:
        out.append(plant_interface(code.manifest, sim, fmi, fp))
    return out


def build_fmu(ctrl: Derivation, code: EmittedCode, fmu: Interface) -> tuple[FmuFiles, bytes]:
    """The files of one FMU and its archive (binary compiled for this host)."""
    files = render(fmu, code, ctrl.model.simulation.d if fmu.kind == "plant" else None)
    return files, archive(files, fmu.fmi, compile_binary(files))


def export(ctrl: Derivation, code: EmittedCode, out_dir: str | os.PathLike, fmi: int = 2, dr: str = "exact",
           plant: bool = False, force: bool = False) -> list[ExportedFmu]:
    """Write the FMU(s) of the build `code` of `ctrl` into out_dir (see the module doc)."""
    check_request(ctrl.model, ctrl.model.name, fmi, dr, plant)
    targets = check_targets(out_dir, ctrl.model.name, plant, force)
    fmus = interfaces(ctrl, code, fmi, dr, plant)
    archives = [build_fmu(ctrl, code, fmu)[1] for fmu in fmus]
    _write_all(Path(out_dir), list(zip(targets, archives)))
    return [ExportedFmu(t, fmu, len(data)) for t, fmu, data in zip(targets, fmus, archives)]


def written_by_fogen(path: Path) -> bool:
    """True for a regular file that is a zip whose modelDescription.xml says generationTool="fogen ..."."""
    try:
        if path.is_symlink() or not path.is_file():
            return False
        with zipfile.ZipFile(path) as zf:
            head = zf.read("modelDescription.xml")[:4096]
        return b'generationTool="fogen ' in head
    except (OSError, KeyError, zipfile.BadZipFile):
        return False


def _write_all(out_dir: Path, items: list[tuple[Path, bytes]]) -> None:
    """Every file or none (fogen.core.files.replace_together: temporaries beside the targets,
    then the renames)."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        replace_together([(target, lambda fh, data=data: fh.write(data)) for target, data in items])
    except OSError as exc:
        raise FogenError(f"cannot write {echo(os.fspath(out_dir), 120)}: {exc.strerror or exc}") from None
