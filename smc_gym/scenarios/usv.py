"""USV leader-follower formation scenarios (docs/usv.md#scenarios).

A scenario holds the formation as data: the number of followers N, the directed
communication graph (adjacency over the nodes ordered L, 1, ..., N; ``a_ij > 0`` means
follower i receives j's information), the offsets ``E_iL`` (desired eta_i - eta_L) and the
initial states of the followers, state order per follower ``[x, y, psi, u, v, r]`` (m, m, rad,
m/s, m/s, rad/s), followers concatenated. The leader is a virtual reference (no dynamics).

Any N >= 2 and any directed graph in which the leader reaches every follower (a spanning tree
rooted at the leader) is accepted; otherwise a :class:`~smc_gym.errors.ConfigError` names the
unreachable followers. Build your own with :func:`formation_scenario`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from smc_gym.backend import SCALAR
from smc_gym.errors import ConfigError
from smc_gym.scenarios.base import FixedState, Reference, Scenario, UniformState

DEFAULT = "usv_paper_ex1"


# ------------------------------------------------------------------------------ the leader
@dataclass(frozen=True)
class CircleLeader(Reference):
    """Virtual leader on a circle with the tangent heading (docs/usv.md#leader) [P]/[C]:

    eta_L = [cx + radius sin(omega t), cy + radius cos(omega t), psi0 - omega t]

    (m, m, rad); with omega > 0 it moves counterclockwise in the NED north-east plane and its
    body velocity is exactly nu_L = [radius omega, 0, -omega]. ``__call__`` gives eta_L and
    its first two derivatives, :meth:`jerk` the third (broadcast to the followers).
    """

    radius: float = 3.0  # (m)
    omega: float = 1.0  # (rad/s)
    cx: float = 0.0  # centre, north (m)
    cy: float = 0.0  # centre, east (m)
    psi0: float = 0.0  # heading at t = 0 (rad)

    n = 3

    def __call__(self, t, xp=SCALAR):
        a, w = self.radius, self.omega
        sn, cs = xp.sin(w * t), xp.cos(w * t)
        r = [self.cx + a * sn, self.cy + a * cs, self.psi0 - w * t]
        rd = [a * w * cs, -a * w * sn, -w + t * 0.0]
        rdd = [-a * w * w * sn, -a * w * w * cs, t * 0.0]
        return r, rd, rdd

    def jerk(self, t, xp=SCALAR):
        a, w = self.radius, self.omega
        w3 = a * w * w * w
        return [-w3 * xp.cos(w * t), w3 * xp.sin(w * t), t * 0.0]


# ----------------------------------------------------------------------------- graph checks
def adjacency_from_edges(n_followers: int, edges: Sequence[tuple[Any, int]]) -> tuple[tuple[float, ...], ...]:
    """Adjacency (nodes L, 1..N) from edges ``(sender, receiver)``; the leader is ``"L"`` or 0."""
    a = [[0.0] * (n_followers + 1) for _ in range(n_followers + 1)]
    for sender, receiver in edges:
        j = 0 if sender in ("L", 0) else int(sender)
        i = int(receiver)
        if not (1 <= i <= n_followers and 0 <= j <= n_followers) or i == j:
            raise ConfigError(f"edge {(sender, receiver)!r}: receiver must be a follower 1..{n_followers}, sender 'L' or another follower")
        a[i][j] = 1.0
    return tuple(tuple(r) for r in a)


def validate_graph(adjacency: Sequence[Sequence[float]], n_followers: int, where: str) -> tuple[tuple[float, ...], ...]:
    """Check shape, entries and that the leader reaches every follower; return it as tuples."""
    try:
        a = tuple(tuple(float(v) for v in row) for row in adjacency)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: adjacency must be an (N+1)x(N+1) matrix of numbers, got {adjacency!r}") from exc
    n = n_followers + 1
    if len(a) != n or any(len(row) != n for row in a):
        raise ConfigError(f"{where}: adjacency must be {n}x{n} (nodes L, 1..{n_followers}), got {[len(r) for r in a]} rows")
    for i, row in enumerate(a):
        for j, v in enumerate(row):
            if not math.isfinite(v) or v < 0.0:
                raise ConfigError(f"{where}: adjacency[{i}][{j}] = {v!r}; entries must be finite and >= 0")
    if any(v != 0.0 for v in a[0]):
        raise ConfigError(f"{where}: the leader (row 0) is a virtual reference and receives nothing; row 0 must be zero, got {a[0]}")
    if any(a[i][i] != 0.0 for i in range(n)):
        raise ConfigError(f"{where}: adjacency must have a zero diagonal (no self-loops)")
    # breadth-first search from the leader along j -> i whenever a_ij > 0
    reached = {0}
    frontier = [0]
    while frontier:
        j = frontier.pop()
        for i in range(1, n):
            if i not in reached and a[i][j] > 0.0:
                reached.add(i)
                frontier.append(i)
    missing = [f"usv_{i}" for i in range(1, n) if i not in reached]
    if missing:
        raise ConfigError(
            f"{where}: the communication graph has no spanning tree rooted at the leader; "
            f"followers {missing} are not reachable from the leader L. Add an edge to each of "
            "them from the leader or from a reachable follower (a_ij > 0: i receives j)."
        )
    return a


# ------------------------------------------------------------------------------ scenarios
@dataclass(frozen=True)
class USVScenario(Scenario):
    """A formation scenario: the base Scenario plus the graph and the offsets (see module doc).

    ``adjacency``: (N+1)x(N+1), nodes L, 1..N, row = receiver. ``offsets``: N triples E_iL
    (m, m, rad), the desired eta_i - eta_L; E_ij = E_iL - E_jL. The initial state has 6N entries.
    """

    adjacency: tuple[tuple[float, ...], ...] = ()
    offsets: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self):
        super().__post_init__()
        where = f"USV scenario {self.name!r}"
        if not hasattr(self.reference, "jerk"):
            raise ConfigError(f"{where}: the reference is the leader and needs a jerk(t, xp) method (e.g. CircleLeader)")
        n = len(self.offsets)
        if n < 2:
            raise ConfigError(f"{where}: need at least 2 followers (offsets E_iL), got {n}")
        offs = []
        for i, e in enumerate(self.offsets):
            try:
                e = tuple(float(v) for v in e)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"{where}: offset E_{i + 1}L must be 3 numbers, got {e!r}") from exc
            if len(e) != 3 or not all(math.isfinite(v) for v in e):
                raise ConfigError(f"{where}: offset E_{i + 1}L must be 3 finite numbers (m, m, rad), got {e!r}")
            offs.append(e)
        object.__setattr__(self, "offsets", tuple(offs))
        object.__setattr__(self, "adjacency", validate_graph(self.adjacency, n, where))
        n0 = len(self.initial_state.values)
        if n0 != 6 * n:
            raise ConfigError(f"{where}: initial state must have 6 N = {6 * n} entries ([x, y, psi, u, v, r] per follower), got {n0}")

    @property
    def n_followers(self) -> int:
        return len(self.offsets)


def formation_scenario(
    name: str,
    adjacency: Sequence[Sequence[float]],
    offsets: Sequence[Sequence[float]],
    initial_state: Any,
    *,
    leader: Reference | None = None,
    duration: float = 30.0,
    settings: Mapping[str, Any] | None = None,
    description: str = "",
    version: str = "1",
) -> USVScenario:
    """A formation of N = len(offsets) followers on any graph the leader reaches.

    ``initial_state``: a FixedState / UniformState, or a sequence of 6N numbers (or of N
    sextuples) taken as fixed.
    """
    if not hasattr(initial_state, "sample"):
        flat: list[float] = []
        for v in initial_state:
            flat.extend(v if isinstance(v, (list, tuple)) else [v])
        initial_state = FixedState(tuple(flat))
    random = isinstance(initial_state, UniformState) or any(v == "random" for v in (settings or {}).values())
    return USVScenario(
        name, "usv", duration, initial_state, leader or CircleLeader(), dict(settings or {}), version,
        description, random, adjacency=adjacency, offsets=offsets,
    )


_S48 = math.sqrt(48.0)
_PAPER_GRAPH = ((0.0, 0.0, 0.0), (1.0, 0.0, 1.0), (1.0, 1.0, 0.0))  # A of docs/usv.md#graph-and-formation-errors, printed
_X0 = (-3.0, 3.0, 5.0 * math.pi / 6.0, 0.0, 0.0, 0.0, -1.0, -5.0, math.pi, 0.0, 0.0, 0.0)  # [A]
_X0_POS = (3.0, 3.0, 5.0 * math.pi / 6.0, 0.0, 0.0, 0.0, 1.0, -5.0, math.pi, 0.0, 0.0, 0.0)
_E = ((-_S48, 4.0, 0.0), (-_S48, -4.0, 0.0))  # [A]: equilateral triangle of side 8 m
_E_POS = ((_S48, 4.0, 0.0), (_S48, -4.0, 0.0))
_E_ALT4 = ((-4.0, 4.0, 0.0), (-4.0, -4.0, 0.0))

# 3 followers on a non-trivial graph [C]: L -> 1, 3 -> 1, 1 -> 2, 1 -> 3, 2 -> 3; followers 2
# and 3 never hear the leader (they follow it through 1); a column behind the leader
# with a V behind follower 1.
_TRI3_GRAPH = adjacency_from_edges(3, [("L", 1), (3, 1), (1, 2), (1, 3), (2, 3)])
_TRI3_E = ((-4.0, 0.0, 0.0), (-8.0, 4.0, 0.0), (-8.0, -4.0, 0.0))
_TRI3_X0 = (-2.0, 1.0, 0.5, 0.0, 0.0, 0.0, -6.0, 5.0, 0.0, 0.0, 0.0, 0.0, -7.0, -3.0, -0.5, 0.0, 0.0, 0.0)

# training: the default formation with perturbed initial states and a random disturbance scale
_DX = (2.0, 2.0, 0.5, 0.5, 0.3, 0.2)  # half-widths per follower state [C]
_TRAIN_X0 = UniformState(
    tuple(v - _DX[k % 6] for k, v in enumerate(_X0)), tuple(v + _DX[k % 6] for k, v in enumerate(_X0))
)

SCENARIOS: dict[str, USVScenario] = {
    s.name: s
    for s in (
        formation_scenario(
            "usv_paper_ex1", _PAPER_GRAPH, _E, _X0,
            description="paper Examples 1-2: leader on a 3 m circle, 2 followers, trailing triangle of side 8 m",
        ),
        formation_scenario(
            "usv_paper_ex1_pos", _PAPER_GRAPH, _E_POS, _X0_POS,
            description="paper example read with the fewest minus signs restored (E_x = +sqrt48)",
        ),
        formation_scenario(
            "usv_paper_ex1_alt4", _PAPER_GRAPH, _E_ALT4, _X0,
            description="paper example with E_1L = [-4, 4, 0], E_2L = [-4, -4, 0]",
        ),
        formation_scenario(
            "usv_nominal", _PAPER_GRAPH, _E, _X0, settings={"disturbance_scale": 0.0},
            description="paper example on the nominal plant (disturbance_scale = 0)",
        ),
        formation_scenario(
            "usv_triangle3", _TRI3_GRAPH, _TRI3_E, _TRI3_X0,
            description="3 followers, L->1, 3->1, 1->2, 1->3, 2->3 (only follower 1 hears the leader)",
        ),
        formation_scenario(
            "usv_train", _PAPER_GRAPH, _E, _TRAIN_X0, settings={"disturbance_scale": "random"},
            description="paper formation, initial states perturbed (+-2 m, +-0.5 rad, ...), disturbance_scale ~ U[0, 2]",
        ),
    )
}
