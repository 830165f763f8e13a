"""The configuration's error: every invalid value is a ConfigError whose message names the key."""

from __future__ import annotations


class ConfigError(ValueError):
    """An invalid configuration; the message names the offending key."""


def require(cond: bool, key: str, message: str) -> None:
    if not cond:
        raise ConfigError(f"{key}: {message}")
