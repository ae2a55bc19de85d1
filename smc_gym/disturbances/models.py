"""Additive disturbance signals d(t, x) with a stated entry point."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_gym.backend import SCALAR
from smc_gym.errors import ConfigError


class Disturbance:
    """Base: ``d(t, x, xp) -> list`` of ``n`` components entering at ``entry``."""

    entry: str = "torque"
    n: int = 1

    def reset(self, rng: np.random.Generator) -> Disturbance:
        """Return the concrete disturbance of one episode (random parts drawn from ``rng``)."""
        return self

    def __call__(self, t, x=None, xp=SCALAR) -> list:  # pragma: no cover - abstract
        raise NotImplementedError

    def scaled(self, k: float) -> Disturbance:
        return ScaledDisturbance(self, float(k))


@dataclass(frozen=True)
class ZeroDisturbance(Disturbance):
    n: int = 1
    entry: str = "torque"

    def __call__(self, t, x=None, xp=SCALAR):
        z = t * 0.0
        return [z] * self.n


@dataclass(frozen=True)
class ConstantDisturbance(Disturbance):
    values: tuple[float, ...]
    entry: str = "torque"

    @property
    def n(self) -> int:
        return len(self.values)

    def __call__(self, t, x=None, xp=SCALAR):
        z = t * 0.0
        return [v + z for v in self.values]


@dataclass(frozen=True)
class Sinusoids(Disturbance):
    """d_c(t) = sum_j sin_amp[c][j] sin(sin_w[c][j] t) + cos_amp[c][j] cos(cos_w[c][j] t).

    Each channel is a sum of sines and cosines (the form of the QTR's Delta M and the
    cart-pole's d(t) = sin t); units are those of ``entry``.
    """

    sin_amp: tuple[tuple[float, ...], ...]
    sin_w: tuple[tuple[float, ...], ...]
    cos_amp: tuple[tuple[float, ...], ...] = ()
    cos_w: tuple[tuple[float, ...], ...] = ()
    entry: str = "torque"

    @property
    def n(self) -> int:
        return len(self.sin_amp)

    def __call__(self, t, x=None, xp=SCALAR):
        out = []
        for c in range(self.n):
            v = t * 0.0
            for a, w in zip(self.sin_amp[c], self.sin_w[c]):
                v = v + a * xp.sin(w * t)
            if self.cos_amp:
                for a, w in zip(self.cos_amp[c], self.cos_w[c]):
                    v = v + a * xp.cos(w * t)
            out.append(v)
        return out


@dataclass(frozen=True)
class HalfSinePulses(Disturbance):
    """Sum of half-sine pulses: amp[j][c] sin(pi (t - t0[j]) / width) on [t0[j], t0[j] + width)."""

    t0: tuple[float, ...]
    amp: tuple[tuple[float, ...], ...]
    width: float = 1.0
    entry: str = "torque"

    @property
    def n(self) -> int:
        return len(self.amp[0]) if self.amp else 0

    def __call__(self, t, x=None, xp=SCALAR):
        out = [t * 0.0 for _ in range(self.n)]
        for j, t0 in enumerate(self.t0):
            on = ((t >= t0) * (t < t0 + self.width)) * 1.0
            shape = on * xp.sin(np.pi * (t - t0) / self.width)
            for c in range(self.n):
                out[c] = out[c] + self.amp[j][c] * shape
        return out


@dataclass(frozen=True)
class ScaledDisturbance(Disturbance):
    inner: Disturbance
    k: float

    @property
    def n(self) -> int:
        return self.inner.n

    @property
    def entry(self) -> str:  # type: ignore[override]
        return self.inner.entry

    def reset(self, rng):
        return ScaledDisturbance(self.inner.reset(rng), self.k)

    def __call__(self, t, x=None, xp=SCALAR):
        return [self.k * v for v in self.inner(t, x, xp)]


@dataclass(frozen=True)
class SumDisturbance(Disturbance):
    parts: tuple[Disturbance, ...]

    @property
    def n(self) -> int:
        return self.parts[0].n

    def reset(self, rng):
        return SumDisturbance(tuple(p.reset(rng) for p in self.parts))

    def __call__(self, t, x=None, xp=SCALAR):
        out = self.parts[0](t, x, xp)
        for p in self.parts[1:]:
            out = [a + b for a, b in zip(out, p(t, x, xp))]
        return out


DISTURBANCES: dict[str, type] = {
    "zero": ZeroDisturbance,
    "constant": ConstantDisturbance,
    "sinusoids": Sinusoids,
    "half_sine_pulses": HalfSinePulses,
}


def _freeze(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def make_disturbance(spec: dict) -> Disturbance:
    """Build a disturbance from ``{"type": name, **fields}``; unknown types or keys are refused."""
    if not isinstance(spec, dict) or "type" not in spec:
        raise ConfigError(f"a disturbance spec is a dict with a 'type' key, got {spec!r}")
    kind = spec["type"]
    if kind not in DISTURBANCES:
        raise ConfigError(f"unknown disturbance type {kind!r}; allowed: {sorted(DISTURBANCES)}")
    cls = DISTURBANCES[kind]
    allowed = {f.name for f in dataclasses.fields(cls)}
    fields = {k: _freeze(v) for k, v in spec.items() if k != "type"}
    unknown = sorted(set(fields) - allowed)
    if unknown:
        raise ConfigError(f"disturbance {kind!r}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    try:
        return cls(**fields)
    except TypeError as exc:
        raise ConfigError(f"disturbance {kind!r}: {exc}") from exc
