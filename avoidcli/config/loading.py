"""Loading a config: strictly from YAML (an unknown key names the closest valid one, a value of
the wrong type names its field), overridden from the command line with ``--set section.field=value``
(the value parsed as YAML), and written back as YAML."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal

import yaml

from avoidcli.config.checks import WRITTEN_WHEN_SET, ConfigError, at_default
from avoidcli.config.schema import Config
from avoidcli.util.fileio import check_yaml_limits, read_yaml


def to_dict(obj: Any) -> Any:
    """A dataclass as plain YAML-ready data (tuples become lists), without the fields marked
    ``written_when_set`` that hold their default (``from_dict`` gives them back)."""
    if dataclasses.is_dataclass(obj):
        return {
            f.name: to_dict(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if not (f.metadata.get(WRITTEN_WHEN_SET) and at_default(f, getattr(obj, f.name)))
        }
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def _coerce(value: Any, tp: Any, where: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    bad = lambda what: ConfigError(f"{source}: field '{where}' {what}")  # noqa: E731
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise bad(f"must be a mapping of {tp.__name__} fields, got {type(value).__name__}")
        return from_dict(tp, value, source, prefix=where + ".")
    if origin is Literal:
        if value not in args:
            raise bad(f"must be one of {', '.join(map(repr, args))}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        for a in args:
            try:
                return _coerce(value, a, where, source)
            except ConfigError as e:
                if isinstance(value, dict) and dataclasses.is_dataclass(a):
                    raise e from None  # a mapping meant for that section: its own error names the field
        raise bad(f"has the wrong type: {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad(f"must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]", source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise bad(f"must be a list of {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{where}[{i}]", source) for i, (v, a) in enumerate(zip(value, args)))
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise bad(f"must be a list, got {value!r}")
        return [_coerce(v, args[0], f"{where}[{i}]", source) for i, v in enumerate(value)]
    return _coerce_scalar(value, tp, bad)


_EXPONENT_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _coerce_scalar(value: Any, tp: Any, bad) -> Any:
    """A leaf value checked against its type (bool, int, float, str, dict, None); any other type passes."""
    if tp is bool:
        if not isinstance(value, bool):
            raise bad(f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(f"must be an integer, got {value!r}")
        if not -(2**63) <= value < 2**63:  # seeds and counts go to numpy and torch as int64
            raise bad(f"must fit in 64 bits, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, str) and _EXPONENT_NUMBER.fullmatch(value):
            value = float(value)  # YAML 1.1 (PyYAML) reads 1e-4 as a string: it has no dot
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad(f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise bad(f"must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise bad(f"must be a string, got {value!r}")
        return value
    if tp is dict:
        if not isinstance(value, dict):
            raise bad(f"must be a mapping, got {type(value).__name__}")
        return value
    if tp is type(None):
        if value is not None:
            raise bad("must be null")
        return None
    return value


def from_dict(cls: type, data: dict, source: str = "config", prefix: str = "", base: Any = None) -> Any:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys.

    Fields missing from ``data`` keep their value in ``base`` (by default ``cls()``), so
    a partial section only changes what it names, however the section's default was made.
    """
    base = cls() if base is None else base
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f"did you mean '{prefix}{close[0]}'?" if close else f"valid keys: {', '.join(names)}"
            raise ConfigError(f"{source}: unknown config key {prefix + str(key)!r}; {hint}")
    kwargs = {}
    for key in names:
        current = getattr(base, key)
        if key not in data:
            kwargs[key] = current
        elif dataclasses.is_dataclass(hints[key]):
            value = data[key]
            if not isinstance(value, dict):
                raise ConfigError(
                    f"{source}: field '{prefix}{key}' must be a mapping of "
                    f"{hints[key].__name__} fields, got {type(value).__name__}"
                )
            kwargs[key] = from_dict(hints[key], value, source, prefix + key + ".", current)
        else:
            kwargs[key] = _coerce(data[key], hints[key], prefix + key, source)
    try:
        return cls(**kwargs)
    except ConfigError as e:
        # a check of a nested section names its field without the section's path: put it in
        message, field_at = str(e), "config field '"
        if prefix and message.startswith(field_at) and not message.startswith(field_at + prefix):
            name, parts = message[len(field_at) :], prefix.rstrip(".").split(".")
            # a check that names its field from its own section down ('sim.latency_ticks') under a longer
            # path (a suite family's 'families[1].sim.') keeps that section once
            head = next(
                (".".join(parts[:i]) + "." for i in range(1, len(parts)) if name.startswith(".".join(parts[i:]) + ".")),
                prefix,
            )
            message = field_at + head + name
        raise ConfigError(f"{source}: {message}") from None


def apply_overrides(data: dict, overrides: list[str], source: str = "--set") -> dict:
    """Apply ``a.b.c=value`` overrides to nested ``data`` (the value is parsed as YAML)."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"{source} {item!r}: expected KEY=VALUE, e.g. --set train.lr=0.0003")
        key, raw = item.split("=", 1)
        check_yaml_limits(raw, f"{source} {key.strip()}", "config value")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        node = data
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{source} {item!r}: {p!r} is not a section")
        node[parts[-1]] = value
    return data


def _read_config_file(path: Path) -> dict:
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found; pass an existing file, e.g. --config configs/quick.yaml")
    # the pure-Python loader, as before: PyYAML's C loader reads some odd scalars differently
    loaded = read_yaml(path, "config file", "fix the syntax there", ConfigError, yaml.SafeLoader)
    if loaded is None:
        loaded = {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{path}: a config must be a mapping of sections, e.g. 'sim:'")
    return loaded


def _base_config(path: Path, data: dict, seen: tuple[Path, ...]) -> Config | None:
    """The config that ``data`` (the file ``path``'s mapping) names as its ``base:`` (relative to it),
    itself loaded so (a base of a base), or None where it names none; ``base`` is taken out of ``data``."""
    if "base" not in data:
        return None
    base = data.pop("base")
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: field 'base' must name a config file, e.g. base: quick.yaml")
    base_path = (path.parent / base).resolve()
    if base_path in seen or base_path == path.resolve():
        raise ConfigError(f"{path}: field 'base' {base!r} leads back to itself; name a config without that loop")
    base_data = _read_config_file(base_path)
    below = _base_config(base_path, base_data, (*seen, path.resolve()))
    return from_dict(Config, base_data, str(base_path), base=below)


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> Config:
    """Load a pipeline config from YAML (or the defaults), then apply overrides. A file may name
    ``base: other.yaml`` (relative to it): a recipe that says only what it changes of another config,
    its values over that config's as a partial section goes over the defaults (``from_dict``'s base)."""
    data: dict = {}
    source, base = "defaults", None
    if path is not None:
        path = Path(path)
        source = str(path)
        data = _read_config_file(path)
        base = _base_config(path, data, ())
    if overrides:
        data = apply_overrides(data, overrides)
        source += " (with --set)"
    return from_dict(Config, data, source, base=base)


def dump_config(cfg: Any) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)
