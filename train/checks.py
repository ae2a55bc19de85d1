"""Value checks of ``smc-train``'s config keys and flags: each ``check(key, value, what)``
raises :class:`smc_gym.errors.ConfigError` with a one-line message naming the key and what is
allowed. Used by :mod:`train.validate`'s tables."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from smc_gym.errors import ConfigError


def _fail(key: str, value: Any, allowed: str, what: str = "") -> None:
    where = f" ({what})" if what else ""
    raise ConfigError(f"{key}={value!r}{where}: must be {allowed}")


# ------------------------------------------------------------------------ value checks
def _is_int(v: Any) -> bool:
    """An integer, or an integral float (YAML ``!!float 2e5``), never a bool."""
    if isinstance(v, bool):
        return False
    if isinstance(v, int):
        return True
    return isinstance(v, float) and math.isfinite(v) and v == int(v)


def _as_float(v: Any) -> float | None:
    """A finite number (numeric strings such as YAML 1.1's ``"3e-4"`` too), else None."""
    if isinstance(v, bool):
        return None
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            return None
    if isinstance(v, (int, float)) and math.isfinite(float(v)):
        return float(v)
    return None


def int_at_least(lo: int, optional: bool = False, also: tuple[int, ...] = ()) -> Callable[[str, Any, str], None]:
    def check(key: str, v: Any, what: str = "") -> None:
        if optional and v is None:
            return
        if not _is_int(v) or not (int(v) >= lo or int(v) in also):
            alt = "".join(f" or {a}" for a in also)
            none = " or null" if optional else ""
            _fail(key, v, f"an integer >= {lo}{alt}{none}", what)

    return check


def number(lo: float | None = None, hi: float | None = None, lo_open: bool = True, optional: bool = False,
           words: tuple[str, ...] = ()) -> Callable[[str, Any, str], None]:
    """A finite number in (lo, hi] (``lo_open=False``: [lo, hi]); ``words``: strings also allowed
    (a word ending in ``_`` is a prefix followed by a positive number, e.g. SAC's ``auto_0.1``)."""

    def word_ok(v: Any) -> bool:
        if not isinstance(v, str):
            return False
        for w in words:
            if v == w:
                return True
            if w.endswith("_") and v.startswith(w):
                x = _as_float(v[len(w):])
                if x is not None and x > 0:
                    return True
        return False

    def check(key: str, v: Any, what: str = "") -> None:
        if (optional and v is None) or word_ok(v):
            return
        x = _as_float(v)
        ok = x is not None and (lo is None or (x > lo if lo_open else x >= lo)) and (hi is None or x <= hi)
        if not ok:
            if lo is not None and hi is not None:
                rng = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
            elif lo is not None:
                rng = f"a number {'>' if lo_open else '>='} {lo:g}"
            else:
                rng = "a finite number"
            alts = "".join(f" or {w + '<number>' if w.endswith('_') else w!r}" for w in words)
            _fail(key, v, rng + alts + (" or null" if optional else ""), what)

    return check


def boolean(key: str, v: Any, what: str = "") -> None:
    if not isinstance(v, bool):
        _fail(key, v, "true or false", what)


def mapping(optional: bool = True) -> Callable[[str, Any, str], None]:
    def check(key: str, v: Any, what: str = "") -> None:
        if (optional and v is None) or isinstance(v, dict):
            return
        _fail(key, v, "a mapping (key: value)" + (" or null" if optional else ""), what)

    return check


def one_of(*choices: Any) -> Callable[[str, Any, str], None]:
    def check(key: str, v: Any, what: str = "") -> None:
        if not any(v == c and type(v) is type(c) for c in choices):  # True is not 1
            _fail(key, v, f"one of {list(choices)}", what)

    return check


def seed_range(key: str, v: Any, what: str = "") -> None:
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_int(x) for x in v) and 0 <= int(v[0]) < int(v[1])):
        _fail(key, v, "[low, high) integers with 0 <= low < high", what)


def name_list(key: str, v: Any, what: str = "") -> None:
    if v is None:
        return
    if not (isinstance(v, list) and v and all(isinstance(s, str) and s for s in v)):
        _fail(key, v, "a non-empty list of scenario names or null", what)


def index_list(optional: bool = True) -> Callable[[str, Any, str], None]:
    def check(key: str, v: Any, what: str = "") -> None:
        if optional and v is None:
            return
        if not (isinstance(v, list) and v and all(isinstance(i, int) and not isinstance(i, bool) for i in v)):
            _fail(key, v, "a non-empty list of integer indices" + (" or null" if optional else ""), what)

    return check


def variants(key: str, v: Any, what: str = "") -> None:
    if v is None:
        return
    if not (isinstance(v, list) and v and all(x is None or isinstance(x, dict) for x in v)):
        _fail(key, v, "a non-empty list of env-kwarg mappings or null", what)


def train_freq(key: str, v: Any, what: str = "") -> None:
    if _is_int(v) and int(v) >= 1:
        return
    if (isinstance(v, (list, tuple)) and len(v) == 2 and _is_int(v[0]) and int(v[0]) >= 1
            and v[1] in ("step", "episode")):
        return
    _fail(key, v, "an integer >= 1 or [n, 'step' | 'episode'] with n >= 1", what)


pos_int = int_at_least(1)
nonneg_int = int_at_least(0)
pos = number(0.0)
nonneg = number(0.0, lo_open=False)
unit = number(0.0, 1.0)
