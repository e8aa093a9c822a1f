"""What a config check raises, the check itself, and the mark of a field written only when set."""

from __future__ import annotations

import dataclasses
from typing import Any

from avoidcli.errors import AvoidError

#: Metadata key of a field that the written config leaves out while it holds its default (``written_when_set``)
WRITTEN_WHEN_SET = "avoid_written_when_set"


class ConfigError(AvoidError):
    pass


def require(ok: bool, name: str, fix: str) -> None:
    """Refuse a value: ``config field '<name>' <fix>`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"config field '{name}' {fix}")


def written_when_set(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field for an option added after runs were made without it, off by default: the
    written config (``to_dict``, so config.yaml, checkpoints and every hash of a section) leaves it
    out while it holds its default, so those runs keep their bytes; reading such a config gives
    the default back. The world format does the same with its later fields."""
    return dataclasses.field(default=default, default_factory=default_factory, metadata={WRITTEN_WHEN_SET: True})


def at_default(f: dataclasses.Field, value: Any) -> bool:
    """Whether ``value`` is field ``f``'s default."""
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    return value == default
