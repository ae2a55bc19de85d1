"""Typed, validated settings: env kwargs and the values a scenario sets for them.

Each environment declares its settings as one frozen dataclass (a :class:`Settings`
subclass, :mod:`smc_gym.envs.settings`), each field a :func:`setting` carrying its
:class:`Param` (kind, default, range, doc with units); ``schema()`` is the ``{name: Param}``
table read from those fields. Values are resolved in the order field default < scenario
setting < explicit env kwarg (an explicit ``None`` means "not given": the scenario's value).
Everything is validated before any simulation starts; an error names the key, what was
given and what is allowed. The env keeps the result as ``env.cfg``, an instance of its
settings class (attribute access ``cfg.torque_limit``; ``cfg["torque_limit"]`` reads the same).
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

import numpy as np

from smc_gym.errors import ConfigError, check_keys

# Bounds of the time settings every env shares (dt, duration, substeps).
DT_MAX = 1.0  # control period (s): every plant here needs far less
DURATION_MAX = 1.0e6  # episode horizon (s), about 11.6 days
MAX_EPISODE_STEPS = 10**9  # round(duration / dt): the step counter and t = k dt stay exact
SUBSTEPS_MAX = 10_000  # RK4 sub-steps per control period


def is_real(value: Any) -> bool:
    """A real number: Python int/float or a numpy integer/float, never a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def as_float(value: Any) -> float:
    """``float(value)`` of a real number; ``math.inf`` for an int beyond the float range."""
    try:
        return float(value)
    except OverflowError:
        return math.inf


def as_integral(value: Any) -> int | None:
    """``int(value)`` of a Python/numpy integer or of a finite integral float; None for any
    other real number."""
    if isinstance(value, numbers.Integral):
        return int(value)
    f = float(value)
    return int(f) if math.isfinite(f) and f.is_integer() else None


def real_in(name: str, value: Any, where: str, low: float, high: float, *, low_open: bool = True,
            unit: str = "") -> float:
    """``float(value)`` if ``value`` is a finite real number in (low, high] (or [low, high])."""
    rng = f"{'(' if low_open else '['}{low!r}, {high!r}]{' ' + unit if unit else ''}"
    if not is_real(value):
        raise ConfigError(f"{where}: {name} must be a number in {rng}, got {value!r}")
    v = as_float(value)
    if not math.isfinite(v) or v > high or v < low or (low_open and v == low):
        raise ConfigError(f"{where}: {name}={value!r} is out of range; allowed: a finite number in {rng}")
    return v


def integer_in(name: str, value: Any, where: str, low: int, high: int) -> int:
    """``int(value)`` for a Python/numpy integer (or an integral float) in [low, high]."""
    rng = f"[{low}, {high}]"
    if not is_real(value):
        raise ConfigError(f"{where}: {name} must be an integer in {rng}, got {value!r}")
    v = as_integral(value)
    if v is None:
        raise ConfigError(f"{where}: {name} must be an integer in {rng}, got the non-integral {value!r}")
    if not low <= v <= high:
        raise ConfigError(f"{where}: {name}={value!r} is out of range; allowed: an integer in {rng}")
    return v


def check_dt(value: Any, where: str) -> float:
    """The control period (s): a finite number in (0, DT_MAX]."""
    return real_in("dt", value, where, 0.0, DT_MAX, unit="s")


def check_duration(value: Any, where: str) -> float:
    """An episode horizon (s): a finite number in (0, DURATION_MAX]."""
    return real_in("duration", value, where, 0.0, DURATION_MAX, unit="s")


def check_substeps(value: Any, where: str) -> int:
    """RK4 sub-steps per control period: an integer in [1, SUBSTEPS_MAX]."""
    return integer_in("substeps", value, where, 1, SUBSTEPS_MAX)


def episode_steps(duration: float, dt: float, where: str) -> int:
    """Control steps of an episode, ``round(duration / dt)``: needs dt <= duration and at most
    MAX_EPISODE_STEPS steps (the checked values of :func:`check_duration`/:func:`check_dt`)."""
    if dt > duration:
        raise ConfigError(
            f"{where}: dt={dt!r} s is longer than duration={duration!r} s; allowed: dt <= duration "
            "(an episode has at least one control step)"
        )
    n = duration / dt
    if n > MAX_EPISODE_STEPS + 0.5:
        raise ConfigError(
            f"{where}: duration / dt = {duration!r} / {dt!r} gives {n:.3g} steps; allowed: at most "
            f"{MAX_EPISODE_STEPS} steps (a longer dt or a shorter duration)"
        )
    return max(1, int(round(n)))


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
    # math.inf accepted: "off" / "no limit" (None always means "not given"); the string "none"
    # is read as math.inf with a DeprecationWarning (its old spelling)
    inf_off: bool = False

    def validate(self, name: str, value: Any, where: str) -> Any:
        if value is None:
            if self.allow_none:
                return None
            raise ConfigError(f"{where}: {name}=None is not allowed; expected {self.describe()}")
        if self.inf_off and isinstance(value, str) and value == "none":
            warnings.warn(f"{where}: {name}='none' is deprecated; pass math.inf (off / no limit)", DeprecationWarning,
                          stacklevel=2)
            return math.inf
        if self.inf_off and is_real(value) and as_float(value) == math.inf:
            return math.inf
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
            if not is_real(value):
                raise ConfigError(f"{where}: {name} must be a number, got {value!r}; expected {self.describe()}")
            if k == "int":
                v = as_integral(value)
                if v is None:
                    raise ConfigError(f"{where}: {name} must be an integer, got {value!r}; expected {self.describe()}")
            else:
                v = _to_float(name, value, where)
            self._check_range(name, v, where)
            return v
        if k == "vector":
            if is_real(value):
                value = (_to_float(name, value, where),) * (self.length or 1)
            if isinstance(value, np.ndarray) and value.ndim == 1:
                value = value.tolist()
            if not isinstance(value, Sequence) or isinstance(value, str):
                raise ConfigError(f"{where}: {name} must be a sequence of {self.length} numbers, got {value!r}")
            if self.length is not None and len(value) != self.length:
                raise ConfigError(f"{where}: {name} must have {self.length} entries, got {len(value)}")
            out = []
            for x in value:
                if not is_real(x):
                    raise ConfigError(f"{where}: {name} entries must be numbers, got {x!r}")
                fx = _to_float(name, x, where)
                self._check_range(name, fx, where)
                out.append(fx)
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
        if self.inf_off:
            extra += " or math.inf (off)"
        if self.kind == "vector":
            return f"{self.length} numbers in {rng}{extra}{none}"
        return f"a {self.kind} in {rng}{extra}{none}"



def time_settings(dt: Any, duration: Any, substeps: Any, defaults: tuple[float, float, int],
                  where: str) -> tuple[float, float, int, int]:
    """``(dt, duration, substeps, max_steps)`` of an env, each checked (None: the ``defaults``
    ``(dt, duration, substeps)`` of the env class and its scenario): every env's constructor
    resolves its time settings through this one rule."""
    dt = check_dt(defaults[0] if dt is None else dt, where)
    duration = check_duration(defaults[1] if duration is None else duration, where)
    substeps = check_substeps(defaults[2] if substeps is None else substeps, where)
    return dt, duration, substeps, episode_steps(duration, dt, where)


def _to_float(name: str, value: Any, where: str) -> float:
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range
        raise ConfigError(f"{where}: {name} must be finite, got {value!r}") from None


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


def setting(kind: str, default: Any, doc: str = "", **kw: Any) -> Any:
    """A field of a :class:`Settings` dataclass: ``default`` as the field's default and its
    :class:`Param` (``kind``, ``doc`` with units, range/choices ``**kw``) as the field's metadata."""
    return field(default=default, metadata={"param": Param(kind, default, doc, **kw)})


S = TypeVar("S", bound="Settings")


@dataclass(frozen=True)
class Settings:
    """Base of an env's typed settings: a frozen dataclass whose fields are made with :func:`setting`.

    ``cls.schema()`` gives the ``{name: Param}`` table, ``cls.resolve(...)`` the validated
    instance (field default < scenario setting < explicit kwarg). An instance also reads by
    key (``cfg["name"]``, ``"name" in cfg``, ``cfg.keys()``), as the dict it replaces.
    """

    @classmethod
    def schema(cls) -> dict[str, Param]:
        return {f.name: f.metadata["param"] for f in fields(cls)}

    @classmethod
    def resolve(cls: type[S], scenario_settings: Mapping[str, Any], kwargs: Mapping[str, Any], where: str) -> S:
        return cls(**resolve_settings(cls.schema(), scenario_settings, kwargs, where))

    def __getitem__(self, name: str) -> Any:
        if not isinstance(name, str) or name not in self.__dataclass_fields__:
            raise KeyError(name)
        return getattr(self, name)

    def __contains__(self, name: object) -> bool:
        return name in self.__dataclass_fields__

    def keys(self) -> list[str]:
        return list(self.__dataclass_fields__)

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}
