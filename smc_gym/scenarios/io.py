"""Scenarios from plain data (dict or YAML), validated before any simulation starts.

Layout (every key but ``name``, ``plant``, ``duration``, ``initial_state`` and ``reference``
is optional)::

    name: my_step
    plant: qtr                      # cartpole | qtr | hover | usv
    duration: 20.0                  # s, finite, > 0
    version: "1"
    description: a 3/5/2 deg step
    initial_state: {fixed: [0, 0, 0, 0, 0, 0]}          # or {uniform: {low: [...], high: [...]}}
    reference: {type: constant, values: [0.05, 0.09, 0.03]}
    #          {type: sine, amplitude: [...], omega: [...], phase: [...], offset: [...]}
    #          {type: steps, times: [0, 10], values: [[...], [...]]}
    #          {type: random_steps, times: [0, 10], low: [...], high: [...]}
    settings: {disturbance_scale: 0.5}   # env kwargs; checked against the env's schema by gym.make

Unknown keys, wrong types, non-finite numbers and non-positive durations raise
:class:`~smc_gym.errors.ConfigError` naming the key and the allowed values. A plant's own
settings (e.g. the USV graph) are validated by its env's schema at construction, also before
any simulation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from smc_gym.errors import ConfigError
from smc_gym.scenarios.base import (
    ConstantReference,
    FixedState,
    RandomSteps,
    Scenario,
    SineReference,
    StepSequence,
    UniformState,
)

PLANTS = ("cartpole", "qtr", "hover", "usv")
_TOP = {"name", "plant", "duration", "initial_state", "reference", "settings", "version", "description"}
_REQUIRED = {"name", "plant", "duration", "initial_state", "reference"}
_REFS: dict[str, tuple[type, set[str], set[str]]] = {
    "constant": (ConstantReference, {"values"}, set()),
    "sine": (SineReference, {"amplitude", "omega"}, {"phase", "offset"}),
    "steps": (StepSequence, {"times", "values"}, set()),
    "random_steps": (RandomSteps, {"times", "low", "high"}, set()),
}


def _keys(d: Any, allowed: set[str], required: set[str], where: str) -> None:
    if not isinstance(d, Mapping):
        raise ConfigError(f"{where}: expected a mapping with keys {sorted(allowed)}, got {type(d).__name__}")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(d))
    if missing:
        raise ConfigError(f"{where}: missing key(s) {missing}")


def _numbers(v: Any, where: str, depth: int = 1) -> tuple:
    if depth == 0:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{where}: expected a finite number, got {v!r}")
        return float(v)  # type: ignore[return-value]
    if not isinstance(v, (list, tuple)) or not v:
        raise ConfigError(f"{where}: expected a non-empty list of numbers, got {v!r}")
    return tuple(_numbers(x, f"{where}[{i}]", depth - 1) for i, x in enumerate(v))


def scenario_from_dict(d: Mapping[str, Any]) -> Scenario:
    """Build a :class:`Scenario` from plain data (see the module docstring)."""
    _keys(d, _TOP, _REQUIRED, "scenario")
    where = f"scenario {d.get('name')!r}"
    name = d["name"]
    if not isinstance(name, str) or not name:
        raise ConfigError(f"scenario: 'name' must be a non-empty string, got {name!r}")
    if d["plant"] not in PLANTS:
        raise ConfigError(f"{where}: 'plant' must be one of {list(PLANTS)}, got {d['plant']!r}")
    dur = d["duration"]
    if isinstance(dur, bool) or not isinstance(dur, (int, float)) or not math.isfinite(dur) or dur <= 0:
        raise ConfigError(f"{where}: 'duration' must be a finite number > 0 (s), got {dur!r}")
    ist = d["initial_state"]
    _keys(ist, {"fixed", "uniform"}, set(), f"{where}: initial_state")
    if len(ist) != 1:
        raise ConfigError(f"{where}: initial_state needs exactly one of ['fixed', 'uniform']")
    if "fixed" in ist:
        x0: Any = FixedState(_numbers(ist["fixed"], f"{where}: initial_state.fixed"))
    else:
        u = ist["uniform"]
        _keys(u, {"low", "high"}, {"low", "high"}, f"{where}: initial_state.uniform")
        x0 = UniformState(_numbers(u["low"], f"{where}: initial_state.uniform.low"),
                          _numbers(u["high"], f"{where}: initial_state.uniform.high"))
    ref = d["reference"]
    if not isinstance(ref, Mapping) or ref.get("type") not in _REFS:
        raise ConfigError(f"{where}: reference.type must be one of {sorted(_REFS)}, got {getattr(ref, 'get', lambda k: ref)('type')!r}")
    cls, req, opt = _REFS[ref["type"]]
    _keys(ref, req | opt | {"type"}, req | {"type"}, f"{where}: reference")
    fields = {}
    for k, v in ref.items():
        if k == "type":
            continue
        depth = 2 if (k == "values" and ref["type"] == "steps") else 1
        fields[k] = _numbers(v, f"{where}: reference.{k}", depth)
    reference = cls(**fields)
    settings = d.get("settings", {}) or {}
    if not isinstance(settings, Mapping):
        raise ConfigError(f"{where}: 'settings' must be a mapping of env kwargs, got {type(settings).__name__}")
    for k, v in settings.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{where}: settings.{k} must be finite, got {v!r}")
    random = isinstance(x0, UniformState) or isinstance(reference, RandomSteps) or any(
        v == "random" for v in settings.values()
    )
    return Scenario(
        name=name, plant=d["plant"], duration=float(dur), initial_state=x0, reference=reference,
        settings=dict(settings), version=str(d.get("version", "1")), description=str(d.get("description", "")),
        random=random,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a YAML file (``yaml.safe_load``: data only, no code)."""
    import yaml

    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    return scenario_from_dict(data)
