"""The one Jinja environment of the C backend (templates/*.j2).

Every C text fogen emits -- the controller's files (fogen.codegen.emit), the fixed-memory
integrator (fogen.codegen.integrator_c) and the on-target differentiator
(fogen.codegen.differentiator_c) -- is rendered here, so one set of options
(trim_blocks, lstrip_blocks, StrictUndefined, no escaping) holds for all of it. The FMU's glue (fogen.fmu.sources) keeps its own environment: its
templates live in templates/fmu/ and escape their XML.
"""

from __future__ import annotations

import dataclasses
import functools

import jinja2

from fogen.core.resources import templates_dir

TEMPLATE_DIR = templates_dir()


@functools.lru_cache(maxsize=1)
def template_env() -> jinja2.Environment:
    """One environment per process: it compiles each template once (jinja reloads a changed file)."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)), keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True, autoescape=False,
    )


def fields_of(context) -> dict:
    """A context dataclass as the keyword arguments of a render (shallow: the values stay objects)."""
    return {f.name: getattr(context, f.name) for f in dataclasses.fields(context)}


def render(template: str, context=None, **extra) -> str:
    """`template` rendered with the fields of the dataclass `context` and `extra`."""
    values = fields_of(context) if context is not None else {}
    return template_env().get_template(template).render(**values, **extra)
