"""Stage 6: FMI co-simulation FMUs of a build (docs/fmu.md).

    interface.py  the variables, value references and token, from the manifest
    sources.py    the C and XML of the FMU (templates/fmu/), the FMI headers from fmpy
    package.py    the binary for this host and the .fmu archive
    export.py     the front door: export(ctrl, code, out_dir, fmi, dr, plant)
"""
