"""What a config check raises, and the check itself."""

from __future__ import annotations

from avoidcli.errors import AvoidError


class ConfigError(AvoidError):
    pass


def require(ok: bool, name: str, fix: str) -> None:
    """Refuse a value: ``config field '<name>' <fix>`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"config field '{name}' {fix}")
