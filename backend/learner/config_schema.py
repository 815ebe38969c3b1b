"""The run configuration described for other programs: a JSON Schema of any config dataclass
(types, enums, documented ranges, the field docstrings as descriptions), from the dataclasses
themselves, so that the API's schema never restates a field."""

from __future__ import annotations

import ast
import dataclasses
import enum
import functools
import inspect
import itertools
import textwrap
from typing import Any, Literal, get_args, get_origin, get_type_hints

from backend.learner.config import COMMON_FIELDS, Bounds, to_dict


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings (the string right under a field) of a dataclass, or of an enum's
    members, by name."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for prev, node in itertools.pairwise(body):
        target = prev.target if isinstance(prev, ast.AnnAssign) else (
            prev.targets[0] if isinstance(prev, ast.Assign) and len(prev.targets) == 1 else None)  # fmt: skip
        if (
            isinstance(target, ast.Name)
            and isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            docs[target.id] = " ".join(node.value.value.split())
    return docs


def _range(b: Bounds | None) -> dict[str, Any]:
    if b is None:
        return {}
    keys = {"ge": "minimum", "gt": "exclusiveMinimum", "le": "maximum", "lt": "exclusiveMaximum"}
    return {js: getattr(b, k) for k, js in keys.items() if getattr(b, k) is not None}


def _type_schema(tp: Any, f: dataclasses.Field[Any] | None, exclude: frozenset[str], path: str) -> dict[str, Any]:
    bounds = f.metadata.get("bounds") if f is not None else None
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return config_json_schema(tp, exclude, path + ".")
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return {"type": "string", "enum": [m.value for m in tp]}
    origin, args = get_origin(tp), get_args(tp)
    if origin is Literal:
        return {"enum": list(args)}
    if origin is tuple:
        per_item = f.metadata.get("item_bounds") if f is not None else None
        if per_item is not None or (len(args) > 1 and args[-1] is not Ellipsis):
            n = len(per_item) if per_item is not None else len(args)
            items = [
                {**_type_schema(a, None, exclude, path), **_range(per_item[i] if per_item else bounds)}
                for i, a in enumerate(args if len(args) == n else (args[0],) * n)
            ]
            return {"type": "array", "prefixItems": items, "minItems": n, "maxItems": n}
        item = {**_type_schema(args[0], None, exclude, path), **_range(bounds)}
        limit = {"maxItems": bounds.max_len} if isinstance(bounds, Bounds) and bounds.max_len else {}
        return {"type": "array", "items": item, "minItems": 1, **limit}
    if type(None) in args:
        inner = next(a for a in args if a is not type(None))
        return {"anyOf": [_type_schema(inner, f, exclude, path), {"type": "null"}]}
    simple = {bool: "boolean", int: "integer", float: "number", str: "string"}
    if tp in simple:
        return {"type": simple[tp], **_range(bounds)}
    raise TypeError(f"{path}: no JSON Schema for {tp!r}")


def config_json_schema(cls: type, exclude: frozenset[str] = frozenset(), prefix: str = "") -> dict[str, Any]:
    """JSON Schema of the dict :func:`~backend.learner.config.from_dict` accepts for ``cls``:
    every field optional (the dataclass default applies), none unknown; ``exclude`` names dotted
    fields the caller may not set."""
    hints = get_type_hints(cls)
    docs = field_docs(cls)
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        path = prefix + f.name
        if path in exclude:
            continue
        schema = _type_schema(hints[f.name], f, exclude, path)
        if f.name in docs:
            schema["description"] = docs[f.name]
        props[f.name] = schema
    return {"type": "object", "properties": props, "additionalProperties": False}


@dataclasses.dataclass(frozen=True)
class ConfigField:
    """One leaf setting of a config dataclass, as the CLI, the API and the UI present it."""

    path: str
    """Dotted path in the config: ``ldre.alpha``."""
    section: str | None
    """The section (``ldre``), or None for a top-level field."""
    short: str | None
    """Its short name where it has one (COMMON_FIELDS): ``alpha``."""
    type: Any
    field: dataclasses.Field[Any]
    default: Any
    """The default as JSON (enums as values, tuples as lists)."""
    help: str

    @property
    def flag(self) -> str:
        """The CLI option: ``--alpha`` for a short name, else ``--ldre.margin``."""
        return "--" + (self.short or self.path).replace("_", "-")

    def json_schema(self) -> dict[str, Any]:
        return {**_type_schema(self.type, self.field, frozenset(), self.path), "description": self.help}


@functools.cache
def leaf_fields(cls: type) -> tuple[ConfigField, ...]:
    """Every leaf field of ``cls`` (a RunConfig), sections flattened, in declaration order."""
    out: list[ConfigField] = []
    defaults = to_dict(cls())

    def walk(c: type, prefix: str, section: str | None, values: dict[str, Any]) -> None:
        hints, docs = get_type_hints(c), field_docs(c)
        for f in dataclasses.fields(c):
            tp, path = hints[f.name], prefix + f.name
            if dataclasses.is_dataclass(tp) and isinstance(tp, type):
                walk(tp, path + ".", f.name if section is None else f"{section}.{f.name}", values[f.name])
                continue
            out.append(ConfigField(path, section, COMMON_FIELDS.get(path), tp, f, values[f.name], docs.get(f.name, "")))

    walk(cls, "", None, defaults)
    return tuple(out)
