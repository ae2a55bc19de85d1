"""Registry of policies by stable name ``"<plant>/<controller>"``.

Each plant package ``agents.<plant>`` holds a table ``POLICIES = {name: factory}`` (a
callable ``factory(env, **kwargs)``), imported lazily on first use, so adding a plant edits
no shared file. Further tables per plant come from the sources given to
:func:`register_source` (the ``agents`` package registers
``agents.learned.shipped_policies``, the shipped "residual" and "rl" models, when it is
imported, which Python does before any of its modules: this module never imports
agents.learned, which builds its residual's base with :func:`make_policy`, so the two import
no circle). Extra entries can be added at run time with :func:`register_policy`.

Seed entries: ``"<plant>/<controller>#k"`` (k = 0, 1, 2, ..., written without leading zeros)
names seed k of a learned entry; ``"<plant>/<controller>"`` stays seed 0. :func:`split_seed`
is the one parser of the suffix. A source resolves the seed names it knows (listed or not) with
an optional ``source.resolve(plant, controller)`` attribute (``agents.learned.shipped_policies``
has one: it names the missing seed folder); a name with a bad suffix, or a ``#k`` of an entry
that has no seeds, raises :class:`~smc_gym.errors.UnknownPolicyError` saying so.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from typing import Any

from smc_gym.errors import UnknownPolicyError

PLANTS = ("cartpole", "qtr", "hover", "usv")
_EXTRA: dict[str, Callable[..., Any]] = {}
_SOURCES: list[Callable[[str], dict[str, Callable[..., Any]]]] = []
SEED_SEP = "#"
_SEED = re.compile(r"0|[1-9][0-9]*")


def seed_number(text: str) -> int | None:
    """``int(text)`` when ``text`` is a seed number (ASCII digits, no sign, no leading zero), else None."""
    return int(text) if _SEED.fullmatch(text) else None


def seed_of(name: str) -> tuple[str, int] | None:
    """``(base, k)`` when ``name`` is ``base#k`` with a well-formed seed number k (``"0"``,
    ``"1"``, ``"12"``; not ``"01"``, ``"-1"``, ``"x"``), else None (no error: the leaderboard
    groups seed entries with it and leaves other names, e.g. a user's ``ckpt#best``, alone)."""
    base, sep, k = name.rpartition(SEED_SEP)
    n = seed_number(k) if sep and base else None
    return None if n is None else (base, n)


def split_seed(name: str) -> tuple[str, int | None]:
    """``("qtr/residual", 1)`` for ``"qtr/residual#1"``, ``(name, None)`` for a name without
    ``#``; a malformed suffix raises :class:`UnknownPolicyError` naming it and the allowed form."""
    if SEED_SEP not in name:
        return name, None
    got = seed_of(name)
    if got is None:
        raise UnknownPolicyError(
            f"policy {name!r}: bad seed suffix {name.rpartition(SEED_SEP)[2]!r}; a seed entry is "
            f"'<plant>/<controller>#k' with k a non-negative integer without leading zeros (0, 1, 2, ...)")
    return got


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
    if ctrl not in table and SEED_SEP in ctrl:
        return _seed_factory(name, plant, ctrl, table)(env, **kwargs)
    if ctrl not in table:
        raise UnknownPolicyError(f"unknown policy {name!r}; registered policies: {list_policies()}")
    return table[ctrl](env, **kwargs)


def _seed_factory(name: str, plant: str, ctrl: str, table: dict[str, Callable[..., Any]]) -> Callable[..., Any]:
    """The factory of a seed name that no table lists (e.g. ``#0`` of a one-seed entry), from
    the sources' ``resolve``; else the reason it cannot be (bad suffix, missing seed, no seeds)."""
    base, k = split_seed(name)
    for source in _SOURCES:
        resolve = getattr(source, "resolve", None)
        factory = resolve(plant, ctrl) if resolve is not None else None
        if factory is not None:
            return factory
    if base.partition("/")[2] in table:
        raise UnknownPolicyError(f"policy {name!r}: {base!r} has no seed entries (only shipped learned policies, "
                                 f"'<plant>/residual' and '<plant>/rl', have '#k' seeds); use {base!r}")
    raise UnknownPolicyError(f"unknown policy {name!r} (seed {k} of {base!r}, which is not registered); "
                             f"registered policies: {list_policies()}")
