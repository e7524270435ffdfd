"""Decoding a table against the schema, with an error that names the key.

msgspec checks types, ranges, unknown keys and tags; non-finite numbers (TOML allows nan and
inf) are refused first, for every key at once. The message is rewritten as the project writes
it: `controller.guidance.k_x must be > 0, got -1`."""

from __future__ import annotations

import math
import re
from typing import Any, TypeVar

import msgspec

from controller_runtime.errors import ConfigError

T = TypeVar("T")
_AT = re.compile(r"^(?P<what>.*) - at `\$(?P<path>[^`]*)`$")
_EXPECTED = re.compile(r"^Expected `(?P<type>[^`]+)`(?: (?P<op>[<>]=?) (?P<bound>\S+))?(?:, got `(?P<got>[^`]+)`)?$")
_LENGTH = re.compile(r"^Expected `array` of length (?P<op>>= |<= )?(?P<count>\d+)(?:, got (?P<n>\d+))?$")
_TYPES = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
          "object": "a table", "array": "a list"}


def _dotted(prefix: str, path: str) -> str:
    """`$.controller.guidance.k_x` -> `controller.guidance.k_x`, `$.points[1]` -> `points[1]`."""
    path = path.lstrip(".")
    if not prefix:
        return path
    return f"{prefix}.{path}" if path and not path.startswith("[") else prefix + path


def _value_at(data: Any, path: str) -> Any:
    for key, index in re.findall(r"\.([^.\[]+)|\[(\d+)\]", path):
        try:
            data = data[key] if key else data[int(index)]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def check_finite(data: Any, prefix: str = "") -> None:
    """Refuse NaN and infinities anywhere in a decoded TOML/JSON tree, naming the key."""
    if isinstance(data, float) and not math.isfinite(data):
        raise ConfigError(f"{prefix or 'value'} must be a finite number, got {data}")
    if isinstance(data, dict):
        for key, value in data.items():
            check_finite(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(data, list | tuple):
        for i, value in enumerate(data):
            check_finite(value, f"{prefix}[{i}]")


def _rewrite(message: str, kind: Any, data: Any, prefix: str) -> str:
    m = _AT.match(message)
    what, path = (m["what"], m["path"]) if m else (message, "")
    key = _dotted(prefix, path) or "the scenario"
    got = _value_at(data, path)
    if what.startswith("Object contains unknown field"):
        name = what.split("`")[1]
        return f"unknown key {_dotted(key, '.' + name) if path or prefix else name}"
    if what.startswith("Object missing required field"):
        return f"{key} needs the key {what.split('`')[1]}"
    if what.startswith("Invalid value") or what.startswith("Invalid enum value"):
        options = _options_at(kind, data, path)
        listed = f" one of {', '.join(map(str, options))}" if options else " a known option"
        return f"{key} must be{listed}, got {got!r}"
    if e := _EXPECTED.match(what):
        kind = _TYPES.get(e["type"], e["type"])
        rule = f" {e['op']} {_number(e['bound'])}" if e["op"] else ""
        shown = got if not isinstance(got, str) else repr(got)
        return f"{key} must be {kind}{rule}, got {shown}"
    if e := _LENGTH.match(what):
        many = {">= ": "at least ", "<= ": "at most ", None: ""}[e["op"]]
        return f"{key} must be a list of {many}{e['count']} items, got {len(got) if isinstance(got, list) else got}"
    if "matching regex" in what:
        return f"{key} must be letters, digits, '_', '-' or '.' (no path), got {got!r}"
    if key == "the scenario":
        return what
    # a __post_init__ message starts with the field it is about: name it with its table
    return f"{key}.{what}" if re.match(r"^[A-Za-z_][\w/]*(\[\d+\])? ", what) else f"{key}: {what}"


def _options_at(kind: Any, data: Any, path: str) -> list:
    """The values a Literal or a tagged union accepts at `path` (for the message)."""
    info: Any = msgspec.inspect.type_info(kind)
    parts = re.findall(r"\.([^.\[]+)|\[(\d+)\]", path)
    for depth, (key, _index) in enumerate(parts):
        if isinstance(info, msgspec.inspect.UnionType):
            tag = _value_at(data, "".join(f".{k}" if k else f"[{i}]" for k, i in parts[:depth]) + ".type")
            info = next((t for t in info.types if getattr(t, "tag", None) == tag), info)
        if isinstance(info, msgspec.inspect.UnionType) and key == "type":
            return [t.tag for t in info.types if getattr(t, "tag", None)]
        if not isinstance(info, msgspec.inspect.StructType):
            return []
        match = next((f for f in info.fields if f.encode_name == key), None)
        if match is None:
            return []
        info = match.type
    if isinstance(info, msgspec.inspect.LiteralType):
        return list(info.values)
    if isinstance(info, msgspec.inspect.UnionType):
        return [t.tag for t in info.types if getattr(t, "tag", None)]
    return []


def _number(text: str) -> str:
    try:
        value = float(text)
    except ValueError:
        return text
    return f"{value:g}"


def decode(kind: type[T], data: Any, prefix: str = "") -> T:
    """`data` (a TOML table) as `kind`, or ConfigError naming the key and the reason."""
    check_finite(data, prefix)
    try:
        return msgspec.convert(data, kind)
    except msgspec.ValidationError as exc:
        raise ConfigError(_rewrite(str(exc), kind, data, prefix)) from None
