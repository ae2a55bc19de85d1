"""Scenarios as data: initial state, reference with two derivatives, settings, horizon, version.

A scenario never holds code that simulates. Random parts (initial state, reference values)
are ``sample(rng)``-ed at reset from the env's one random stream, giving a concrete scenario
episode. Concrete parts are dataclasses whose fields are floats or tuples of floats, so that
a batch of them stacks into component-first numpy arrays (:func:`stack`), evaluated with the
same code as one episode (see :mod:`smc_gym.backend`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smc_gym.backend import SCALAR
from smc_gym.config import check_duration
from smc_gym.errors import ConfigError

DESCRIPTION_MAX = 10_000  # characters of a scenario's description
NAME_MAX = 200  # characters of a scenario's name and version


def _finite_tuple(name: str, values: Sequence[float], where: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {name} must be a sequence of numbers, got {values!r}") from exc
    if not all(math.isfinite(v) for v in out):
        raise ConfigError(f"{where}: {name} must be finite, got {values!r}")
    return out


# ----------------------------------------------------------------------------- initial states
@dataclass(frozen=True)
class FixedState:
    """A fixed initial state (physical units of the env's state table)."""

    values: tuple[float, ...]

    def __post_init__(self):
        object.__setattr__(self, "values", _finite_tuple("initial_state", self.values, "FixedState"))

    def sample(self, rng: np.random.Generator) -> tuple[float, ...]:
        return self.values


@dataclass(frozen=True)
class UniformState:
    """Initial state drawn per episode from U[low, high] (one ``rng.uniform`` call, all entries)."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self):
        lo = _finite_tuple("low", self.low, "UniformState")
        hi = _finite_tuple("high", self.high, "UniformState")
        if len(lo) != len(hi) or any(a > b for a, b in zip(lo, hi)):
            raise ConfigError(f"UniformState: need len(low) == len(high) and low <= high, got {lo}, {hi}")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    @property
    def values(self) -> tuple[float, ...]:  # the mean, for documentation and sizes
        return tuple(0.5 * (a + b) for a, b in zip(self.low, self.high))

    def sample(self, rng: np.random.Generator) -> tuple[float, ...]:
        return tuple(rng.uniform(self.low, self.high).tolist())


# ------------------------------------------------------------------------------- references
def _channels(where: str, **fields: Any) -> int:
    """Every field a non-empty sequence with the same number of channels as the first; returns it."""
    n = None
    first = None
    for name, v in fields.items():
        try:
            m = len(v)
        except TypeError:
            raise ConfigError(f"{where}: {name} must be a non-empty sequence of numbers, got {v!r}") from None
        if m == 0:
            raise ConfigError(f"{where}: {name} must be a non-empty sequence of numbers (one per channel), got {v!r}")
        if n is None:
            n, first = m, name
        elif m != n:
            raise ConfigError(
                f"{where}: {name} has {m} entries but {first} has {n}; allowed: one entry per channel ({n})"
            )
    return n or 0


def _step_times(times: Any, where: str) -> None:
    """Step times: finite, times[0] = 0, strictly increasing."""
    try:
        ts = [float(t) for t in times]
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: times must be a list of numbers, got {times!r}") from None
    if not ts or not all(math.isfinite(t) for t in ts):
        raise ConfigError(f"{where}: times must be a non-empty list of finite numbers (s), got {times!r}")
    if ts[0] != 0.0:
        raise ConfigError(f"{where}: times[0] must be 0 (values[0] holds from t = 0), got {times!r}")
    if any(b <= a for a, b in zip(ts, ts[1:])):
        raise ConfigError(f"{where}: times must be strictly increasing (s), got {times!r}")


class Reference:
    """Base of references: ``__call__(t, xp) -> (r, rdot, rddot)``, each a list of components.

    ``t`` is a float (one env) or an ``(N,)`` array (a batch, fields stacked component-first).
    """

    n: int

    def sample(self, rng: np.random.Generator) -> Reference:
        return self

    def __call__(self, t, xp=SCALAR):  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class ConstantReference(Reference):
    """r(t) = values for t >= 0 (a step at t = 0 when the initial state differs)."""

    values: tuple[float, ...]

    def __post_init__(self):
        _channels("ConstantReference", values=self.values)

    @property
    def n(self) -> int:
        return len(self.values)

    def __call__(self, t, xp=SCALAR):
        z = t * 0.0
        n = len(self.values)  # len, not the property n: this runs at every step of a single env
        return [v + z for v in self.values], [z] * n, [z] * n


@dataclass(frozen=True)
class SineReference(Reference):
    """r_c(t) = amplitude_c sin(omega_c t + phase_c) + offset_c, with exact derivatives."""

    amplitude: tuple[float, ...]
    omega: tuple[float, ...]
    phase: tuple[float, ...] = ()
    offset: tuple[float, ...] = ()

    def __post_init__(self):
        n = len(self.amplitude)
        if not self.phase:
            object.__setattr__(self, "phase", (0.0,) * n)
        if not self.offset:
            object.__setattr__(self, "offset", (0.0,) * n)
        _channels("SineReference", amplitude=self.amplitude, omega=self.omega, phase=self.phase, offset=self.offset)
        # per channel (omega, phase, amplitude, offset, a w, -a w^2) for one env: the products
        # as __call__ groups them ((a * w) * c, ((-a * w) * w) * s), so the same floats
        object.__setattr__(self, "_scalar_terms", tuple(
            (w, ph, a, off, a * w, -a * w * w)
            for a, w, ph, off in zip(self.amplitude, self.omega, self.phase, self.offset)))

    @property
    def n(self) -> int:
        return len(self.amplitude)

    def __call__(self, t, xp=SCALAR):
        if xp is SCALAR:  # one env, every step: math directly, the constant products precomputed
            r, rd, rdd = [], [], []
            for w, ph, a, off, aw, maww in self._scalar_terms:
                arg = w * t + ph
                s = math.sin(arg)
                r.append(a * s + off)
                rd.append(aw * math.cos(arg))
                rdd.append(maww * s)
            return r, rd, rdd
        r, rd, rdd = [], [], []
        for a, w, ph, off in zip(self.amplitude, self.omega, self.phase, self.offset):
            arg = w * t + ph
            s = xp.sin(arg)
            c = xp.cos(arg)
            r.append(a * s + off)
            rd.append(a * w * c)
            rdd.append(-a * w * w * s)
        return r, rd, rdd


@dataclass(frozen=True)
class StepSequence(Reference):
    """Piecewise-constant reference: values[j] on [times[j], times[j+1]); times[0] = 0."""

    times: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]

    def __post_init__(self):
        where = "StepSequence"
        _step_times(self.times, where)
        try:
            rows = len(self.values)
        except TypeError:
            raise ConfigError(f"{where}: values must be a list of value lists, one per step time, got {self.values!r}") from None
        if rows != len(self.times):
            raise ConfigError(
                f"{where}: times has {len(self.times)} entries but values has {rows}; allowed: one value list "
                "per step time (values[j] holds on [times[j], times[j+1]))"
            )
        n = _channels(where, **{"values[0]": self.values[0]})
        for j, row in enumerate(self.values):
            if len(row) != n:
                raise ConfigError(f"{where}: values[{j}] has {len(row)} entries, values[0] has {n}; allowed: the same number for every step")

    @property
    def n(self) -> int:
        return len(self.values[0])

    def __call__(self, t, xp=SCALAR):
        z = t * 0.0
        r = [v + z for v in self.values[0]]
        for j in range(1, len(self.times)):
            on = (t >= self.times[j]) * 1.0
            r = [rc + on * (vj - vp) for rc, vj, vp in zip(r, self.values[j], self.values[j - 1])]
        return r, [z] * len(r), [z] * len(r)


@dataclass(frozen=True)
class RandomSteps(Reference):
    """Steps at ``times`` whose values are drawn per episode from U[low, high] per channel."""

    times: tuple[float, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self):
        where = "RandomSteps"
        _step_times(self.times, where)
        _channels(where, low=self.low, high=self.high)
        if any(a > b for a, b in zip(self.low, self.high)):
            raise ConfigError(f"{where}: need low <= high in every channel, got low={self.low!r}, high={self.high!r}")

    @property
    def n(self) -> int:
        return len(self.low)

    def sample(self, rng: np.random.Generator) -> StepSequence:
        vals = rng.uniform(self.low, self.high, size=(len(self.times), len(self.low)))
        return StepSequence(tuple(self.times), tuple(tuple(v) for v in vals.tolist()))

    def __call__(self, t, xp=SCALAR):
        raise TypeError("RandomSteps must be sample()-d before it is evaluated")


# -------------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    """A named task for one plant: what happens, not how it is simulated.

    Attributes:
        name: registry name, e.g. ``"cartpole_paper_case1"``.
        plant: the plant it belongs to (``"cartpole"``, ``"qtr"``, ``"hover"``, ``"usv"``).
        duration: horizon T (s); the episode is truncated after round(T / dt) steps.
        initial_state: FixedState or UniformState, in the env's state order and units.
        reference: a Reference (or one to ``sample``).
        settings: values of env kwargs this scenario sets (validated by the env's schema).
        version: bumped whenever the scenario's numbers change.
        description: one line for docs and the leaderboard.
    """

    name: str
    plant: str
    duration: float
    initial_state: Any
    reference: Any
    settings: Mapping[str, Any] = field(default_factory=dict)
    version: str = "1"
    description: str = ""
    random: bool = False  # True when anything is drawn per episode

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"Scenario: name must be a non-empty string, got {self.name!r}")
        if len(self.name) > NAME_MAX:
            raise ConfigError(f"Scenario: name must be at most {NAME_MAX} characters, got {len(self.name)}")
        check_duration(self.duration, f"Scenario {self.name!r}")
        if not isinstance(self.description, str) or len(self.description) > DESCRIPTION_MAX:
            got = f"{len(self.description)} characters" if isinstance(self.description, str) else repr(type(self.description).__name__)
            raise ConfigError(
                f"Scenario {self.name!r}: description must be a plain string of at most {DESCRIPTION_MAX} characters, got {got}"
            )
        if not isinstance(self.version, str) or len(self.version) > NAME_MAX:
            raise ConfigError(f"Scenario {self.name!r}: version must be a string of at most {NAME_MAX} characters, got {self.version!r:.80}")
        if not hasattr(self.initial_state, "sample"):
            raise ConfigError(f"Scenario {self.name!r}: initial_state must be FixedState or UniformState")
        if not isinstance(self.reference, Reference):
            raise ConfigError(f"Scenario {self.name!r}: reference must be a Reference, got {self.reference!r}")
        object.__setattr__(self, "settings", dict(self.settings))

    def replace(self, **changes) -> Scenario:
        return dataclasses.replace(self, **changes)


# ---------------------------------------------------------------------- batching of dataclasses
def stack(objs: Sequence[Any]) -> Any:
    """Stack same-class dataclasses into one whose fields are component-first arrays.

    A scalar field becomes shape (N,), a tuple field (n, N), a tuple of tuples (m, n, N), so
    that indexing a stacked field gives per-component ``(N,)`` arrays, exactly as indexing one
    object's tuple gives floats.
    """
    first = objs[0]
    if any(type(o) is not type(first) for o in objs):
        raise ConfigError(f"cannot batch different classes {sorted({type(o).__name__ for o in objs})}")
    kw = {}
    for f in dataclasses.fields(first):
        arr = np.asarray([getattr(o, f.name) for o in objs], dtype=np.float64)
        kw[f.name] = np.ascontiguousarray(np.moveaxis(arr, 0, -1))
    out = object.__new__(type(first))
    for k, v in kw.items():
        object.__setattr__(out, k, v)
    return out


def set_index(stacked: Any, i: int, obj: Any) -> None:
    """Write one object's values into entry ``i`` of a stacked dataclass (in place)."""
    for f in dataclasses.fields(obj):
        getattr(stacked, f.name)[..., i] = np.asarray(getattr(obj, f.name), dtype=np.float64)
