"""YAML layers: their node graphs, and what is wrong with one, in a line naming the field.

``pydrake.common.yaml.yaml_load_typed`` reports a wrong value without its
place (``could not convert string to float: 'fast'``) and a YAML syntax
error over several lines. :func:`parse_layer` parses a layer's text as
Drake's loader does (a tagged mapping such as ``!FocalLength {x: 550}``
gets a ``_tag`` entry) and turns a syntax error into
``LINE:COLUMN: problem``; :func:`schema_problem` walks a schema (a
dataclass, or a Drake config type with ``__fields__``) along the parsed
data and names the first value the schema cannot take, by its dotted path:
``camera.config.fps: expected a float, got 'fast'``.

The accepted conversions are Drake's (``_convert_yaml_primitive_to_schema_type``):
an int for a float, an integral float for an int, a string that Python parses
as the number, ``true``/``false`` for a bool; nothing else.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common import pretty_class_name

_PRIMITIVES = (bool, int, float, str)
_NAMES = {bool: "true or false", int: "an integer", float: "a float", str: "a string"}


class YamlSyntaxError(ValueError):
    """Text that is not YAML: ``problem`` at ``line``, ``column`` (1-based; None if unknown).

    Its message is ``LINE:COLUMN: YAML syntax error: problem``.
    """

    def __init__(self, problem: str, line: int | None = None, column: int | None = None):
        where = f"{line}:{column}: " if line is not None else ""
        super().__init__(f"{where}YAML syntax error: {problem}")
        self.problem, self.line, self.column = problem, line, column


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader that reads Drake's type tags (``!FocalLength``) as Drake does."""


def _construct_tagged(loader: yaml.SafeLoader, tag: str, node: yaml.Node):
    if isinstance(node, yaml.MappingNode):
        return {**loader.construct_mapping(node, deep=True), "_tag": f"!{tag}"}
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_Loader.add_multi_constructor("!", _construct_tagged)


def parse_layer(text: str):
    """The parsed YAML of ``text``; tagged mappings get a ``_tag`` entry (as in Drake).

    Raises
    ------
    YamlSyntaxError
        For text that is not YAML, with the line and column of the problem.
    """
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        raise _syntax_error(err) from None


def _syntax_error(err: yaml.YAMLError) -> YamlSyntaxError:
    if isinstance(err, yaml.MarkedYAMLError):
        mark = err.problem_mark or err.context_mark
        problem = " ".join(str(err.problem or err.context or "invalid YAML").split())
        if mark is not None:
            return YamlSyntaxError(problem, mark.line + 1, mark.column + 1)
        return YamlSyntaxError(problem)
    return YamlSyntaxError(" ".join(str(err).split()))


def compose_mapping(text: str) -> yaml.MappingNode | None:
    """The YAML node graph of ``text`` (tags kept: ``!FocalLength``, ``!Reduced``), or
    None for an empty document.

    Raises
    ------
    YamlSyntaxError
        For text that is not YAML, or a document that is not a mapping.
    """
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as err:
        raise _syntax_error(err) from None
    if node is not None and not isinstance(node, yaml.MappingNode):
        raise YamlSyntaxError("expected a mapping of fields", node.start_mark.line + 1, 1)
    return node


def get_key(node: yaml.MappingNode, key: str) -> yaml.Node | None:
    """The value node of ``key`` in the mapping ``node``, or None."""
    for k, v in node.value:
        if isinstance(k, yaml.ScalarNode) and k.value == key:
            return v
    return None


def pop_key(node: yaml.MappingNode, key: str) -> yaml.Node | None:
    """Removes ``key`` from the mapping ``node``; its value node, or None."""
    for i, (k, v) in enumerate(node.value):
        if isinstance(k, yaml.ScalarNode) and k.value == key:
            del node.value[i]
            return v
    return None


def node_text(node: yaml.Node) -> str:
    """YAML text of ``node`` (tags kept), which :func:`compose_mapping` reads back."""
    return yaml.serialize(node, Dumper=yaml.SafeDumper, allow_unicode=True, width=10**6)


def schema_fields(schema: type) -> dict[str, object] | None:
    """The fields (name → type) of a dataclass or a Drake config type; None for others."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints.get(f.name, f.type) for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if isinstance(schema, type) and fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _got(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list {value!r}" if len(repr(value)) <= 40 else "a list"
    return repr(value)


def _primitive_ok(value, schema: type) -> bool:
    """Whether ``yaml_load_typed`` converts the parsed scalar ``value`` to ``schema``."""
    kind = type(value)
    if kind is schema or (kind is int and schema is float):
        return True
    if kind is float and schema is int:
        return value.is_integer()
    if kind is str and schema in (float, int):
        try:
            schema(value)
        except ValueError:
            return False
        return True
    return kind is str and schema is bool and value in ("true", "false")


def expected(schema) -> str:
    """What a value of the type ``schema`` is, in words (``a float``, ``a list of floats``)."""
    if schema in _NAMES:
        return _NAMES[schema]
    origin, args = typing.get_origin(schema), typing.get_args(schema)
    if origin is list:
        inner = expected(args[0])
        return "a list of " + (inner.split(" ", 1)[1] + "s" if " " in inner else inner)
    if origin in (typing.Union, types.UnionType):
        options = [expected(a) for a in args if a is not type(None)]
        text = " or ".join(dict.fromkeys(options))
        return f"{text} or null" if type(None) in args else text
    if schema is np.ndarray:
        return "a list of floats"
    if schema is Path:
        return "a string (a path)"
    return f"a mapping of {getattr(schema, '__name__', str(schema))} fields"


def _join(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


def _mapping_problem(schema: type, fields: dict, value, path: str) -> str | None:
    if not isinstance(value, dict):
        return f"{path}: expected {expected(schema)}, got {_got(value)}"
    for key, item in value.items():
        if key == "_tag":
            continue
        if key not in fields:
            owner = path or "the scenario"
            lower = {name.lower(): name for name in fields}
            close = difflib.get_close_matches(str(key).lower(), list(lower), n=1)
            hint = f" (did you mean {_join(path, lower[close[0]])}?)" if close else ""
            return (
                f"{_join(path, key)}: unknown field{hint}; the fields of {owner} are "
                f"{', '.join(fields)}"
            )
        problem = schema_problem(fields[key], item, _join(path, key))
        if problem:
            return problem
    return None


def _union_problem(schema, args: tuple, value, path: str) -> str | None:
    if value is None and type(None) in args:
        return None
    options = [a for a in args if a is not type(None)]
    if isinstance(value, dict):
        tag = value.get("_tag")
        if tag is None:
            return schema_problem(options[0], value, path)
        for option in options:
            if "!" + pretty_class_name(option).split("[", 1)[0] == tag:
                return schema_problem(option, value, path)
        names = ", ".join("!" + pretty_class_name(o).split("[", 1)[0] for o in options)
        return f"{path}: unknown type tag {tag}; expected one of {names}"
    if isinstance(value, list):
        return schema_problem(options[0], value, path)
    if any(o in _PRIMITIVES and _primitive_ok(value, o) for o in options):
        return None
    if len(options) == 1 and options[0] not in _PRIMITIVES:
        return schema_problem(options[0], value, path)
    return f"{path}: expected {expected(schema)}, got {_got(value)}"


def _list_problem(schema, item_schema, value, path: str) -> str | None:
    if not isinstance(value, list):
        return f"{path}: expected {expected(schema)}, got {_got(value)}"
    for k, item in enumerate(value):
        problem = schema_problem(item_schema, item, f"{path}[{k}]")
        if problem:
            return problem
    return None


def schema_problem(schema, value, path: str = "") -> str | None:
    """The first part of the parsed YAML ``value`` that ``schema`` cannot take, or None.

    Parameters
    ----------
    schema : a type: a primitive, ``list[...]``, ``Optional``/``Union``,
        ``numpy.ndarray``, a dataclass or a Drake config type.
    value : the parsed YAML (:func:`parse_layer`).
    path : the dotted path of ``value`` in the scenario ("" for the root).

    Returns
    -------
    ``"<path>: expected <what>, got <value>"`` (or ``unknown field``), or None
    when every value fits.
    """
    if schema in _PRIMITIVES:
        if isinstance(value, (list, dict)) or not _primitive_ok(value, schema):
            return f"{path}: expected {expected(schema)}, got {_got(value)}"
        return None
    origin, args = typing.get_origin(schema), typing.get_args(schema)
    if origin in (typing.Union, types.UnionType):
        return _union_problem(schema, args, value, path)
    if origin is list:
        return _list_problem(schema, args[0], value, path)
    if schema is np.ndarray:
        return _list_problem(schema, float, value, path)
    if schema is Path:
        return schema_problem(str, value, path)
    fields = schema_fields(schema)
    if fields is None:
        return None  # a type this walk does not know: leave it to yaml_load_typed
    return _mapping_problem(schema, fields, value, path)
