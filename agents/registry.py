"""Registry of policies by stable name ``"<plant>/<controller>"``.

Each plant package ``agents.<plant>`` holds a table ``POLICIES = {name: factory}`` (a
callable ``factory(env, **kwargs)``), imported lazily on first use, so adding a plant edits
no shared file. Further tables per plant come from the sources given to
:func:`register_source` (the ``agents`` package registers
``agents.learned.shipped_policies``, the shipped "residual" and "rl" models, when it is
imported, which Python does before any of its modules: this module never imports
agents.learned, which builds its residual's base with :func:`make_policy`, so the two import
no circle). Extra entries can be added at run time with :func:`register_policy`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from smc_gym.errors import UnknownPolicyError

PLANTS = ("cartpole", "qtr", "hover", "usv")
_EXTRA: dict[str, Callable[..., Any]] = {}
_SOURCES: list[Callable[[str], dict[str, Callable[..., Any]]]] = []


def register_source(source: Callable[[str], dict[str, Callable[..., Any]]]) -> None:
    """Add ``source(plant) -> {controller: factory}`` to every plant's table, after the plant's
    scripted controllers and the sources added before it (once per source)."""
    if source not in _SOURCES:
        _SOURCES.append(source)


def _table(plant: str) -> dict[str, Callable[..., Any]]:
    """Scripted controllers of ``agents.<plant>.POLICIES`` plus the registered sources' tables
    for that plant (the learned policies shipped for it, ``agents.learned.shipped_policies``:
    "residual", "rl")."""
    table: dict[str, Callable[..., Any]] = {}
    try:
        mod = importlib.import_module(f"agents.{plant}")
        table.update(getattr(mod, "POLICIES", {}))
    except ModuleNotFoundError as exc:
        if not (exc.name and exc.name.startswith(f"agents.{plant}")):
            raise
    for source in _SOURCES:
        table.update(source(plant))
    return table


def register_policy(name: str, factory: Callable[..., Any]) -> None:
    """Register ``factory(env, **kwargs)`` under ``name`` (``"plant/controller"``)."""
    if "/" not in name:
        raise ValueError(f"policy names are 'plant/controller', got {name!r}")
    _EXTRA[name] = factory


def list_policies(plant: str | None = None) -> list[str]:
    names = []
    for p in PLANTS if plant is None else (plant,):
        names += [f"{p}/{k}" for k in _table(p)]
    names += [n for n in _EXTRA if plant is None or n.startswith(plant + "/")]
    return names


def make_policy(name: str, env: Any, **kwargs: Any) -> Any:
    """Build the policy ``name`` for ``env`` (a single env, or a vector env for the batched form).

    ``kwargs`` are the controller's gains/switches (e.g. ``beta=40.0``); unknown ones raise a
    TypeError naming the allowed ones.
    """
    if name in _EXTRA:
        return _EXTRA[name](env, **kwargs)
    plant, _, ctrl = name.partition("/")
    table = _table(plant) if plant in PLANTS else {}
    if ctrl not in table:
        raise UnknownPolicyError(f"unknown policy {name!r}; registered policies: {list_policies()}")
    return table[ctrl](env, **kwargs)
