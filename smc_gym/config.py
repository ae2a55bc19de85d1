"""Typed, validated settings: env kwargs and the values a scenario sets for them.

Each environment declares a schema ``{name: Param}``. Values are resolved in the order
schema default < scenario setting < explicit env kwarg (an explicit ``None`` means "not
given": the scenario's value). Everything is validated before any simulation starts; an
error names the key, what was given and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from smc_gym.errors import ConfigError, check_keys


@dataclass(frozen=True)
class Param:
    """One setting: its kind, default, allowed range or choices, and a doc string with units.

    kind: "float", "int", "bool", "choice", "vector" (fixed-length float tuple), "any".
    """

    kind: str
    default: Any
    doc: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None
    length: int | None = None
    allow_none: bool = False
    extra_choices: tuple = ()  # e.g. "random" accepted by a float setting

    def validate(self, name: str, value: Any, where: str) -> Any:
        if value is None:
            if self.allow_none:
                return None
            raise ConfigError(f"{where}: {name}=None is not allowed; expected {self.describe()}")
        if isinstance(value, str) and value in self.extra_choices:
            return value
        k = self.kind
        if k == "any":
            return value
        if k == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: {name} must be a bool, got {value!r}")
            return value
        if k == "choice":
            if value not in self.choices:
                raise ConfigError(
                    f"{where}: {name}={value!r} is not allowed; choose one of {list(self.choices)}"
                )
            return value
        if k in ("float", "int"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where}: {name} must be a number, got {value!r}; expected {self.describe()}")
            if k == "int" and int(value) != value:
                raise ConfigError(f"{where}: {name} must be an integer, got {value!r}")
            v = int(value) if k == "int" else float(value)
            self._check_range(name, v, where)
            return v
        if k == "vector":
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                value = (float(value),) * (self.length or 1)
            if not isinstance(value, Sequence) or isinstance(value, str):
                raise ConfigError(f"{where}: {name} must be a sequence of {self.length} numbers, got {value!r}")
            if self.length is not None and len(value) != self.length:
                raise ConfigError(f"{where}: {name} must have {self.length} entries, got {len(value)}")
            out = []
            for x in value:
                if isinstance(x, bool) or not isinstance(x, (int, float)):
                    raise ConfigError(f"{where}: {name} entries must be numbers, got {x!r}")
                self._check_range(name, float(x), where)
                out.append(float(x))
            return tuple(out)
        raise AssertionError(f"unknown Param kind {k!r}")

    def _check_range(self, name: str, v: float, where: str) -> None:
        if not math.isfinite(v):
            raise ConfigError(f"{where}: {name} must be finite, got {v!r}")
        if (self.low is not None and v < self.low) or (self.high is not None and v > self.high):
            raise ConfigError(f"{where}: {name}={v!r} is out of range; allowed {self.describe()}")

    def describe(self) -> str:
        if self.kind == "choice":
            return f"one of {list(self.choices)}"
        rng = f"[{self.low if self.low is not None else '-inf'}, {self.high if self.high is not None else 'inf'}]"
        extra = f" or one of {list(self.extra_choices)}" if self.extra_choices else ""
        none = " or None" if self.allow_none else ""
        if self.kind == "vector":
            return f"{self.length} numbers in {rng}{extra}{none}"
        return f"a {self.kind} in {rng}{extra}{none}"


def resolve_settings(
    schema: Mapping[str, Param],
    scenario_settings: Mapping[str, Any],
    kwargs: Mapping[str, Any],
    where: str,
) -> dict[str, Any]:
    """Merge defaults, scenario settings and explicit kwargs, validating every value."""
    check_keys(kwargs, schema, where)
    bad = sorted(set(scenario_settings) - set(schema))
    if bad:
        raise ConfigError(f"{where}: scenario sets unknown setting(s) {bad}; allowed: {sorted(schema)}")
    out = {}
    for name, p in schema.items():
        value = p.default
        if name in scenario_settings:
            value = scenario_settings[name]
        if kwargs.get(name) is not None:
            value = kwargs[name]
        out[name] = p.validate(name, value, where)
    return out
