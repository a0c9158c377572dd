"""YAML text -> plain tree (dicts, lists, Scalars) with the line of every key.

The spec is untrusted data: yaml.compose with the SafeLoader (no tags that
build objects), no aliases (billion-laughs), a depth limit, and every failure
turned into a located SpecError. Scalars keep their text (numbers stay exact
downstream). Used by the plant spec and by the sweep/tune configuration files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import yaml

from fogen.core.errors import ECHO_LIMIT, SpecError, echo, one_line

TAG = "tag:yaml.org,2002:"
MAX_YAML_DEPTH = 16


@dataclass(frozen=True)
class Scalar:
    """A YAML scalar as written: its text and its resolved tag."""

    text: str
    tag: str

    @property
    def kind(self) -> str:
        return self.tag.removeprefix(TAG)


def compose(text: str, source: str) -> yaml.Node | None:
    """yaml.compose with every failure turned into a located SpecError."""
    try:
        return yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        detail = "; ".join(one_line(part) for part in (exc.problem, exc.context) if part)
        raise SpecError(source, "", f"YAML syntax error: {detail}", mark.line + 1 if mark else None) from None
    except yaml.reader.ReaderError as exc:
        line = text[: exc.position].count("\n") + 1
        message = f"YAML error: {one_line(exc.reason)} (character {exc.character!r})"
        raise SpecError(source, "", message, line) from None
    except yaml.YAMLError as exc:
        raise SpecError(source, "", f"YAML error: {one_line(str(exc))}") from None
    except RecursionError:
        raise SpecError(source, "", "YAML nesting is too deep") from None


class Tree:
    """Turns a composed YAML node tree into dicts, lists and _Scalars, recording the
    line of every key and element under its dotted path (e.g. `design.Gamma[1]`)."""

    def __init__(self, source: str):
        self.source = source
        self.lines: dict[str, int] = {}
        self._seen: set[int] = set()

    def plain(self, node: yaml.Node, path: str, depth: int) -> Any:
        line = self.lines.get(path, node.start_mark.line + 1)  # an alias's node sits at its anchor
        if depth > MAX_YAML_DEPTH:
            raise SpecError(self.source, path, "nesting is too deep for a spec", line)
        if id(node) in self._seen:
            raise SpecError(self.source, path, "YAML aliases (*name) are not supported: write the value out", line)
        self._seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            return self._mapping(node, path, depth)
        if isinstance(node, yaml.SequenceNode):
            return self._sequence(node, path, depth)
        return Scalar(node.value, node.tag)

    def _mapping(self, node: yaml.MappingNode, path: str, depth: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            line = key_node.start_mark.line + 1
            if not isinstance(key_node, yaml.ScalarNode):
                raise SpecError(self.source, path, "mapping keys must be plain names", line)
            key = key_node.value
            child = f"{path}.{key}" if path else key
            if key in out:
                first = self.lines[child]
                message = f"duplicate key '{shorten(key)}' (first given at line {first})"
                raise SpecError(self.source, child, message, line)
            self.lines[child] = line
            out[key] = self.plain(value_node, child, depth + 1)
        return out

    def _sequence(self, node: yaml.SequenceNode, path: str, depth: int) -> list[Any]:
        out = []
        for index, item in enumerate(node.value):
            child = f"{path}[{index}]"
            self.lines[child] = item.start_mark.line + 1
            out.append(self.plain(item, child, depth + 1))
        return out


def canonical_json(data: Any) -> str:
    """The spec content independent of comments, layout and key order."""

    def plain(value: Any) -> Any:
        if isinstance(value, dict):
            return {key: plain(item) for key, item in value.items()}
        if isinstance(value, list):
            return [plain(item) for item in value]
        return value.text

    return json.dumps(plain(data), sort_keys=True, separators=(",", ":"))


def shorten(text: str, limit: int = ECHO_LIMIT) -> str:
    """User text quoted in a message (fogen.core.errors.echo)."""
    return echo(text, limit)
