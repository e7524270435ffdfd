"""The scenario reference page, written from the schema itself (schema.ScenarioConfig, msgspec):
every table and key with its type, range and default, and what it does from the table's
docstring and the key's own comment in the source. docs/generate_reference.py writes it to
docs/reference/scenario.md; tests/test_docs_site.py checks the page equals this."""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Iterator

import msgspec
import msgspec.inspect as mi

from controller_runtime.scenario.schema import ScenarioConfig

INTRO = """\
Every table and key a scenario file may hold, as the schema that decodes it declares them
(`controller_runtime/scenario/schema.py` and the parameter structs it names). A key left out
takes its default; an unknown key, a wrong type or a value out of range is refused with the key's
path (exit status 2). A table with a `type` key (`[controller]`, `[reference]`) has the keys of the
type it names. `extends = "NAME"` (a built-in or a path relative to the file) starts from another
scenario; this file's tables merge over it, and a table whose `type` changes replaces the base's.

This page is generated: `python docs/generate_reference.py` writes it from the schema."""


def markdown() -> str:
    """The whole page, from ScenarioConfig's type information."""
    root = mi.type_info(ScenarioConfig)
    out = ["# Scenario reference", "", INTRO, ""]
    out += _table("top level", ScenarioConfig, root, depth=2)
    return "\n".join(out).rstrip() + "\n"


def _table(path: str, cls: type, info: mi.StructType, depth: int) -> list[str]:
    heading = "#" * depth
    title = path if path == "top level" else f"`[{path}]`"
    if info.tag is not None:
        title += f' with `{info.tag_field} = "{info.tag}"`'
    out = [f"{heading} {title}", ""]
    doc = _docstring(cls)
    if doc:
        out += [doc, ""]
    rows, nested = [], []
    comments = _comments(cls)
    for f in info.fields:
        sub = _struct_types(f.type)
        if sub and all(s.fields for s in sub):
            nested.append((f, sub))
            rows.append((f.name, _kind(f.type), "", _default(f), f"the table `[{_join(path, f.name)}]`"))
            continue
        rows.append((f.name, _kind(f.type), _range(f.type), _default(f), comments.get(f.name, "")))
    if info.tag is not None:
        rows.insert(0, (info.tag_field, "string", f'`"{info.tag}"`', "", "which of the table's types this is"))
    if rows:
        out += ["| key | type | range | default | what it does |", "|---|---|---|---|---|"]
        out += [f"| `{k}` | {t} | {r} | {d} | {w} |" for k, t, r, d, w in rows]
        out.append("")
    for f, subs in nested:
        for s in subs:
            out += _table(_join(path, f.name), s.cls, s, depth=min(depth + 1, 4) if path != "top level" else depth)
    return out


def _join(path: str, name: str) -> str:
    return name if path == "top level" else f"{path}.{name}"


def _struct_types(t: mi.Type) -> list[mi.StructType]:
    if isinstance(t, mi.StructType):
        return [t]
    if isinstance(t, mi.UnionType) and all(isinstance(x, mi.StructType) for x in t.types):
        return list(t.types)
    return []


def _docstring(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    if doc.startswith(("Base class", "A base class")) or cls.__doc__ is None:
        return ""
    return " ".join(doc.split())


def _comments(cls: type) -> dict[str, str]:
    """Each key's trailing comment in its class body (and its bases'): `name: Type = default  # text`."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not issubclass(klass, msgspec.Struct) or klass is msgspec.Struct:
            continue
        try:
            source = inspect.getsource(klass)
        except (OSError, TypeError):
            continue
        for name, text in re.findall(r"^ {4}(\w+)\s*:[^\n#]*#\s*([^\n]+)$", source, flags=re.M):
            out[name] = _escape(text.strip())
    return out


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


_KINDS = {mi.FloatType: "number", mi.IntType: "integer", mi.BoolType: "boolean", mi.StrType: "string",
          mi.StructType: "table", mi.DictType: "table of name = value"}


def _kind(t: mi.Type) -> str:
    if isinstance(t, mi.UnionType):
        kinds = [_kind(x) for x in t.types if not isinstance(x, mi.NoneType)]
        text = " or ".join(dict.fromkeys(kinds))
        return text + (" (optional)" if any(isinstance(x, mi.NoneType) for x in t.types) else "")
    if isinstance(t, mi.LiteralType):
        return "string" if isinstance(t.values[0], str) else "integer"
    return _KINDS.get(type(t)) or _array_kind(t)


def _array_kind(t: mi.Type) -> str:
    if isinstance(t, mi.TupleType):
        return f"array of {len(t.item_types)} {_kind(t.item_types[0])}s"
    if isinstance(t, mi.ListType):
        return f"array of {_kind(t.item_type)}"
    return type(t).__name__


def _range(t: mi.Type) -> str:
    if isinstance(t, mi.UnionType):
        return " ".join(r for r in (_range(x) for x in t.types) if r)
    if isinstance(t, mi.LiteralType):
        return ", ".join(f"`{_value(v)}`" for v in t.values)
    if isinstance(t, mi.FloatType | mi.IntType):
        parts = [f"{op} {_number(v)}" for op, v in ((">", t.gt), (">=", t.ge), ("<", t.lt), ("<=", t.le))
                 if v is not None]
        return ", ".join(parts)
    if isinstance(t, mi.StrType):
        parts = []
        if t.pattern:
            parts.append(f"matches `{_escape(t.pattern)}`")
        if t.max_length is not None:
            parts.append(f"at most {t.max_length} characters")
        return ", ".join(parts)
    if isinstance(t, mi.ListType) and t.min_length is not None:
        return f"at least {t.min_length} items"
    return ""


def _default(f: mi.Field) -> str:
    if f.required:
        return "required"
    if f.default is not mi.NODEFAULT:
        return "unset" if f.default is None else f"`{_value(f.default)}`"
    value = f.default_factory()
    if isinstance(value, msgspec.Struct):
        tag = value.__struct_config__.tag
        return f'`type = "{tag}"`' if tag is not None else "its keys' defaults"
    return f"`{_value(value)}`"


def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return _number(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    return str(v)


def _number(v: float) -> str:
    if isinstance(v, float) and math.isfinite(v) and abs(v - math.pi / 2) < 1e-15:
        return "pi/2"
    if isinstance(v, float) and math.isfinite(v) and abs(v + math.pi / 2) < 1e-15:
        return "-pi/2"
    return f"{v:g}"


def tables() -> Iterator[str]:
    """Every table's dotted path the page documents (for the test)."""
    for line in markdown().splitlines():
        m = re.match(r"^#+ `\[([\w.]+)\]`", line)
        if m:
            yield m.group(1)
