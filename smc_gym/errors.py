"""A small exception hierarchy: every message says what was given, what is allowed and the fix."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any


class SmcGymError(Exception):
    """Base class of every error raised by smc-gym."""


class InvalidActionError(SmcGymError, ValueError):
    """An action of the wrong shape, type, or with NaN/inf entries."""


class UnknownScenarioError(SmcGymError, KeyError):
    """A scenario name that no environment registers."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class ConfigError(SmcGymError, ValueError):
    """Invalid scenario, env or config data (unknown key, wrong type, out of range)."""


class UnknownPolicyError(SmcGymError, KeyError):
    """A policy name the registry does not know."""

    def __str__(self) -> str:
        return str(self.args[0])


def check_keys(given: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    """Raise a TypeError naming every unknown key and the allowed ones (python-control style)."""
    allowed = sorted(allowed)
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise TypeError(
            f"{where}: unknown keyword argument(s) {unknown}; allowed: {allowed}"
        )
