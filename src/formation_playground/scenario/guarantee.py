"""Which hypotheses of Proposition 15 hold for a scenario: the "certificate".

Proposition 15 gives uniform almost-global asymptotic stability and f_i >= eps_i > 0 when
- the graphs A (positions) and B (velocities) are connected (Assumption 8),
- sum_i alpha_i > 0 and sum_i beta_i > 0,
- k_1i, k_2i, k_3i are positive and distinct, and K_omega,i is symmetric positive definite
  (Theorem 6), and
- every sigma is a saturation and |u_e,i| <= (f_r,i^min - eps_i)/m_i. Since
  |u_e,i| <= sum_j (a_ij M_pij + b_ij M_vij) + alpha_i M_pi + beta_i M_vi =: D_i (from (14)),
  the sufficient check per UAV is D_i < f_r,i^min / m_i, and then
  f_i >= eps_i = f_r,i^min - m_i D_i > 0 by (16).

A failed sufficient check means "not certified", not "unstable": the paper's own non-social run
(D_i = 10 > 9.81 for the middle UAVs) flies fine.

Proposition 15 also assumes what the paper's controller reads: every neighbour's exact
p_e,j, v_e,j (and, through u_e'', two hops away) at every instant, over fixed graphs. A
``communication`` section other than ideal breaks some of that (:func:`communication_hypotheses`)
and the run is then never "certified". One thing survives every setting: the bound
|u_e,i| <= D_i holds whatever values the sigmas are fed, so f_i >= eps_i still holds where the
saturation check passes (16); convergence (9), (11) is what is no longer covered.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..maths.jets import Array
from ..maths.saturation import bound
from .graph import Graph
from .scenario import Scenario, reference_thrust_per_mass


@dataclass(frozen=True)
class Hypothesis:
    """One hypothesis of Proposition 15: what must hold, and where it fails (UAVs counted from
    1 in the words, as the GUI and the paper count them)."""

    name: str  # what must hold, e.g. "position graph A connected"
    broken: str  # the same when it fails, in short: "position graph A not connected"
    reasons: tuple[str, ...] = ()  # one plain sentence per failure (empty: it holds)
    uavs: tuple[int, ...] = ()  # for a per-UAV hypothesis, the UAVs (0-based) that fail it

    @property
    def holds(self) -> bool:
        return not self.reasons


@dataclass(frozen=True)
class Certificate:
    position_graph_connected: bool
    velocity_graph_connected: bool
    alpha_sum_positive: bool
    beta_sum_positive: bool
    k_distinct: Array  # (n,) bool
    K_omega_positive: Array  # (n,) bool
    demand: Array  # D_i, bound on |u_e,i|, m/s^2 (inf if some sigma is linear)
    capacity: Array  # f_r,i^min / m_i, m/s^2
    epsilon: Array  # eps_i = f_r,i^min - m_i D_i, N (the guaranteed thrust floor when > 0)
    communication: tuple[str, ...] = ()  # the hypotheses the communication setting breaks

    @property
    def saturation_ok(self) -> Array:
        return self.demand < self.capacity

    @property
    def certified(self) -> bool:
        return not self.reasons()

    def hypotheses(self) -> tuple[Hypothesis, ...]:
        """Every hypothesis of Proposition 15, in the paper's order, and whether it holds."""

        def per_uav(ok: Array, reason: Callable[[int], str]) -> tuple[tuple[str, ...], tuple]:
            bad = tuple(int(i) for i in np.flatnonzero(~ok))
            return tuple(reason(i) for i in bad), bad

        def saturation(i: int) -> str:
            if np.isinf(self.demand[i]):
                return f"UAV {i + 1}: a linear sigma is unbounded, so |u_e| has no bound"
            return (
                f"UAV {i + 1}: saturation bound {self.demand[i]:.3g} >= f_r,min/m = "
                f"{self.capacity[i]:.3g} m/s^2"
            )

        k_reasons, k_uavs = per_uav(
            self.k_distinct, lambda i: f"UAV {i + 1}: k1, k2, k3 not distinct and positive"
        )
        K_reasons, K_uavs = per_uav(
            self.K_omega_positive, lambda i: f"UAV {i + 1}: K_omega not positive definite"
        )
        s_reasons, s_uavs = per_uav(self.saturation_ok, saturation)
        return (
            Hypothesis(
                "position graph A connected",
                "position graph A not connected",
                () if self.position_graph_connected else ("the position graph A is not connected",),
            ),
            Hypothesis(
                "velocity graph B connected",
                "velocity graph B not connected",
                () if self.velocity_graph_connected else ("the velocity graph B is not connected",),
            ),
            Hypothesis(
                "Σα > 0",
                "Σα = 0",
                ()
                if self.alpha_sum_positive
                else ("sum of alpha_i is 0 (no UAV tracks its position reference)",),
            ),
            Hypothesis(
                "Σβ > 0",
                "Σβ = 0",
                ()
                if self.beta_sum_positive
                else ("sum of beta_i is 0 (no UAV tracks its velocity reference)",),
            ),
            Hypothesis("k1, k2, k3 distinct and positive", "k not distinct", k_reasons, k_uavs),
            Hypothesis("K_ω > 0", "K_ω not positive", K_reasons, K_uavs),
            Hypothesis(
                "saturation bound D_i < f_r,min/m_i", "saturation bound fails", s_reasons, s_uavs
            ),
            Hypothesis("ideal links", "the links are not ideal", self.communication),
        )

    def reasons(self) -> list[str]:
        """Plain-language reasons why the guarantee does not apply (empty: certified)."""
        return [reason for h in self.hypotheses() for reason in h.reasons]

    def summary(self) -> str:
        reasons = self.reasons()
        return "certified" if not reasons else "not certified: " + "; ".join(reasons)


def certify(scenario: Scenario, capacity: Array | None = None) -> Certificate:
    """The certificate of ``scenario``; ``capacity`` (f_r,i^min/m_i) may be passed if known."""
    gains = scenario.model()
    n = scenario.n
    if capacity is None:
        capacity = reference_thrust_per_mass(scenario)[0]
    gp = Graph(n, gains.position_edges)
    gv = Graph(n, gains.velocity_edges)
    demand = (
        np.bincount(gp.edges.ravel(), weights=np.repeat(bound(gains.sigma_pe), 2), minlength=n)
        if len(gp.edges)
        else np.zeros(n)
    )
    if len(gv.edges):
        demand = demand + np.bincount(
            gv.edges.ravel(), weights=np.repeat(bound(gains.sigma_ve), 2), minlength=n
        )
    with np.errstate(invalid="ignore"):  # 0 * inf: a zero weight removes an unbounded term
        own = np.where(gains.alpha > 0, gains.alpha * bound(gains.sigma_p), 0.0) + np.where(
            gains.beta > 0, gains.beta * bound(gains.sigma_v), 0.0
        )
    demand = demand + own
    k = gains.k
    k_ok = (k.min(axis=1) > 0) & (k[:, 0] != k[:, 1]) & (k[:, 1] != k[:, 2]) & (k[:, 0] != k[:, 2])
    eig = np.linalg.eigvalsh(0.5 * (gains.K_omega + np.swapaxes(gains.K_omega, -1, -2)))
    mass = np.array([u.mass for u in scenario.uavs], dtype=float)
    return Certificate(
        position_graph_connected=gp.is_connected(),
        velocity_graph_connected=gv.is_connected(),
        alpha_sum_positive=bool(gains.alpha.sum() > 0),
        beta_sum_positive=bool(gains.beta.sum() > 0),
        k_distinct=k_ok,
        K_omega_positive=eig.min(axis=1) > 0,
        demand=demand,
        capacity=capacity,
        epsilon=mass * (capacity - demand),
        communication=tuple(communication_hypotheses(scenario)),
    )


def communication_hypotheses(scenario: Scenario) -> list[str]:
    """Which hypotheses of Proposition 15 the scenario's communication setting breaks, in plain
    words (empty for ideal links, with or without the section)."""
    c = scenario.communication
    if c is None or c.ideal:
        return []
    out = []
    if c.messages == "position":
        out.append(
            "position-only messages: (14) uses observer estimates v^_e,j instead of v_e,j "
            "(Remark 16), so the closed loop is not (21); no convergence proof covers it"
        )
    if c.rate is not None:
        hold = "a Taylor extrapolation" if c.hold == "taylor" else "a zero-order hold"
        out.append(
            f"sampled links ({c.rate:g} Hz, {hold}): each UAV applies (14) to held neighbour "
            "values, and omega_d, omega_d' come from the held messages, so R_d jumps at every "
            "message and (21) does not hold"
        )
    if c.delay > 0:
        out.append(f"delay {c.delay:g} s: the neighbour values are old (a delayed system)")
    if c.loss is not None:
        out.append(
            f"packet loss ({c.loss.kind.replace('_', '-')}): what UAV i holds of UAV j and what "
            "j holds of i differ, so sigma_ij(p_e,i - p_e,j) = -sigma_ji(p_e,j - p_e,i) fails "
            "(Lemma 3) and with it the Lyapunov function (15)"
        )
    if c.range is not None:
        out.append(
            f"range-limited links ({c.range.radius:g} m): the graphs switch with the state; "
            "Assumption 8 (fixed, connected A and B) can fail during the run"
        )
    return out


def live_connectivity(scenario: Scenario, up: Array) -> tuple[bool, bool]:
    """Whether the live graphs A and B are connected, with ``up`` (one flag per pair of
    ``scenario.network().pairs``) saying which links are in range now."""
    net = scenario.network()
    live = np.asarray(up, dtype=bool)
    a = net.pairs[live & (net.pair_position_edge >= 0)]
    b = net.pairs[live & (net.pair_velocity_edge >= 0)]
    return Graph(scenario.n, a).is_connected(), Graph(scenario.n, b).is_connected()


def disconnections(scenario: Scenario, log: Array, t_end: float) -> list[tuple[float, float]]:
    """The intervals [t0, t1) over which the live graph A or B was disconnected, from a run's
    range log (rows t, pair, up: links.Inbox.log), up to t_end."""
    net = scenario.network()
    up = np.ones(len(net.pairs), dtype=bool)
    rows = np.asarray(log, dtype=float).reshape(-1, 3)
    out: list[tuple[float, float]] = []
    start = None if all(live_connectivity(scenario, up)) else 0.0
    for t in np.unique(rows[:, 0]):
        for _, pair, now_up in rows[rows[:, 0] == t]:  # every switch of that broadcast at once
            up[int(pair)] = now_up > 0
        connected = all(live_connectivity(scenario, up))
        if not connected and start is None:
            start = float(t)
        elif connected and start is not None:
            out.append((start, float(t)))
            start = None
    if start is not None:
        out.append((start, float(t_end)))
    return out


def warnings_for(scenario: Scenario) -> list[str]:
    """Conditions that void the guarantee without being errors (a run still goes ahead)."""
    return certify(scenario).reasons()
