"""Parameter checks that name the offending field and the range its equation needs."""

from __future__ import annotations

import math
from typing import Iterable

from ftismc_drake.util.formatting import first_line


class ConfigError(ValueError):
    """A scenario or gain value is outside the range the method needs.

    `field` is the dotted path of the value in the scenario (e.g. "gains.bsp.alpha").
    """

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def _values(value) -> list[float]:
    return list(value) if isinstance(value, Iterable) and not isinstance(value, str) else [value]


def require_finite(field: str, value) -> None:
    for v in _values(value):
        if not math.isfinite(float(v)):
            raise ConfigError(field, f"must be finite, got {v}")


def require_positive(field: str, value) -> None:
    """Every entry of value must be > 0."""
    require_finite(field, value)
    for v in _values(value):
        if not float(v) > 0.0:
            raise ConfigError(field, f"must be > 0, got {v}")


def require_nonnegative(field: str, value) -> None:
    require_finite(field, value)
    for v in _values(value):
        if not float(v) >= 0.0:
            raise ConfigError(field, f"must be >= 0, got {v}")


def require_open_interval(field: str, value: float, lo: float, hi: float) -> None:
    """lo < value < hi, e.g. the fractional exponents 0 < alpha < 1."""
    require_finite(field, value)
    if not lo < float(value) < hi:
        raise ConfigError(field, f"must satisfy {lo:g} < {field.rsplit('.', 1)[-1]} < {hi:g}, got {value}")


def require_greater(field: str, value: float, lo: float) -> None:
    """value > lo, e.g. the exponents beta > 1."""
    require_finite(field, value)
    if not float(value) > lo:
        raise ConfigError(field, f"must be > {lo:g}, got {value}")


def require_choice(field: str, value: str, choices: Iterable[str]) -> None:
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(field, f"must be one of {', '.join(choices)}; got {value!r}")


def require_length(field: str, value, length: int) -> None:
    if len(value) != length:
        raise ConfigError(field, f"must have {length} entries, got {len(value)}")


def yaml_problem(err: BaseException, where: bool = True) -> str:
    """" at line L, column C: <problem>" of a YAML parse error (its first line if it has no
    problem; no place unless `where`)."""
    mark = getattr(err, "problem_mark", None) if where else None
    at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    return f"{at}: {getattr(err, 'problem', None) or first_line(err)}"


def load_typed_yaml(schema, *, filename=None, data: str | None = None, defaults=None, source: str = ""):
    """`yaml_load_typed` with every failure turned into one ConfigError that names the key.

    Drake's loader reports unknown keys and wrong types without saying where they are
    ("The fields ['duraton'] were unknown to the schema", "could not convert string to float");
    this walks the raw YAML against the schema to find the dotted key, and names `source`
    (the file, or e.g. "--set") so a hand-edited file can be fixed from the message alone.
    """
    from pydrake.common.yaml import yaml_load, yaml_load_typed

    where = f" (in {source or filename or 'YAML'})"
    try:
        return yaml_load_typed(schema=schema, data=data, filename=filename, defaults=defaults)
    except Exception as err:  # Drake's loader raises RuntimeError, ValueError, TypeError, AssertionError, YAMLError
        try:
            raw = yaml_load(data=data, filename=filename)
        except Exception as parse_err:
            raise ConfigError(source or str(filename), f"not valid YAML{yaml_problem(parse_err)}") from err
        if raw is None:
            raise ConfigError(source or str(filename), "is empty; expected a mapping of scenario fields") from err
        found = _locate_yaml_error(schema, raw, "")
        if found is None:
            raise ConfigError(source or str(filename), first_line(err)) from err
        key, message = found
        raise ConfigError(key or "<top level>", message + where) from err


def _schema_fields(schema) -> dict | None:
    """{field name: type} of a dataclass or of a pybind struct bound with __fields__; else None."""
    import dataclasses
    import typing

    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if fields is not None and not isinstance(fields, dict):
        return {f.name: f.type for f in fields}
    return None


def _describe_type(hint) -> str:
    import typing

    names = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
    plurals = {float: "numbers", int: "integers", bool: "booleans", str: "strings"}
    if typing.get_origin(hint) in (list, tuple):
        (item, *_) = typing.get_args(hint) or (None,)
        return f"a list of {plurals.get(item, 'values')}"
    return names.get(hint, getattr(hint, "__name__", str(hint)))


def _locate_yaml_error(schema, raw, path: str) -> tuple[str, str] | None:
    """(dotted key, plain message) of the first entry of `raw` that `schema` cannot load."""
    import difflib

    from pydrake.common.yaml import yaml_dump, yaml_load_typed

    fields = _schema_fields(schema)
    if not isinstance(raw, dict):
        return path, f"must be a mapping of fields ({', '.join(fields or ())}), got {raw!r}"
    for key, value in raw.items():
        dotted = f"{path}.{key}" if path else str(key)
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            return dotted, f"unknown key{hint}; valid keys here: {', '.join(fields)}"
        sub = _schema_fields(fields[key])
        if sub is not None and isinstance(value, dict):
            found = _locate_yaml_error(fields[key], value, dotted)
            if found is not None:
                return found
            continue
        try:
            yaml_load_typed(schema=schema, data=yaml_dump({key: value}))
        except Exception:
            expected = "a mapping of fields" if sub is not None else _describe_type(fields[key])
            got = "nothing" if value is None else repr(value)
            return dotted, f"expected {expected}, got {got}"
    return None
