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

Unknown keys, wrong types, non-finite numbers, durations outside (0, 1e6] s, a
``description`` that is not a plain string of at most 10 000 characters, and inconsistent
references (channel lists of different lengths, ``times`` and ``values`` of different lengths,
step times not starting at 0 or not strictly increasing, ``low > high``) raise
:class:`~smc_gym.errors.ConfigError` naming the key and the allowed values. A reference with
another number of channels than the plant tracks is refused by ``gym.make``. A plant's own
settings are validated by its env's schema at construction, also before any simulation.

Files are read with :func:`smc_gym.yamlio.load_yaml_file`: plain data only, no anchors or
aliases, at most 256 KiB; ``1e-3`` is a number; every error names the file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from smc_gym.config import as_float, check_duration, is_real
from smc_gym.errors import ConfigError
from smc_gym.scenarios.base import (
    DESCRIPTION_MAX,
    NAME_MAX,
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
        f = as_float(v) if is_real(v) else math.nan
        if not math.isfinite(f):
            raise ConfigError(f"{where}: expected a finite number, got {v!r}")
        return f  # type: ignore[return-value]
    if not isinstance(v, (list, tuple)) or not v:
        raise ConfigError(f"{where}: expected a non-empty list of numbers, got {v!r}")
    return tuple(_numbers(x, f"{where}[{i}]", depth - 1) for i, x in enumerate(v))


def scenario_from_dict(d: Mapping[str, Any]) -> Scenario:
    """Build a :class:`Scenario` from plain data (see the module docstring)."""
    _keys(d, _TOP, _REQUIRED, "scenario")
    name = d["name"]
    if not isinstance(name, str) or not name or len(name) > NAME_MAX:
        raise ConfigError(f"scenario: 'name' must be a non-empty string of at most {NAME_MAX} characters, got {name!r:.80}")
    where = f"scenario {name!r}"
    if not isinstance(d["plant"], str) or d["plant"] not in PLANTS:
        raise ConfigError(f"{where}: 'plant' must be one of {list(PLANTS)}, got {d['plant']!r:.80}")
    dur = d["duration"]
    check_duration(dur, where)
    desc = d.get("description", "")
    if not isinstance(desc, str) or len(desc) > DESCRIPTION_MAX:
        got = f"a string of {len(desc)} characters" if isinstance(desc, str) else type(desc).__name__
        raise ConfigError(f"{where}: 'description' must be a plain string of at most {DESCRIPTION_MAX} characters, got {got}")
    version = d.get("version", "1")
    if isinstance(version, bool) or not isinstance(version, (str, int, float)) or len(str(version)) > NAME_MAX:
        raise ConfigError(f"{where}: 'version' must be a short string (or number), got {version!r:.80}")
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
    if not isinstance(ref, Mapping) or not isinstance(ref.get("type"), str) or ref.get("type") not in _REFS:
        raise ConfigError(f"{where}: reference.type must be one of {sorted(_REFS)}, got {getattr(ref, 'get', lambda k: ref)('type')!r}")
    cls, req, opt = _REFS[ref["type"]]
    _keys(ref, req | opt | {"type"}, req | {"type"}, f"{where}: reference")
    fields = {}
    for k, v in ref.items():
        if k == "type":
            continue
        depth = 2 if (k == "values" and ref["type"] == "steps") else 1
        fields[k] = _numbers(v, f"{where}: reference.{k}", depth)
    try:
        reference = cls(**fields)
    except ConfigError as exc:
        raise ConfigError(f"{where}: reference ({ref['type']}): {exc}") from None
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
        settings=dict(settings), version=str(version), description=desc,
        random=random,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a YAML file (:func:`smc_gym.yamlio.load_yaml_file`: plain data
    only, no anchors/aliases, bounded size); every error is a ConfigError naming the file."""
    from smc_gym.yamlio import load_yaml_file

    data = load_yaml_file(path)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: a scenario file must hold one mapping (name, plant, duration, ...), got {type(data).__name__}")
    try:
        return scenario_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
