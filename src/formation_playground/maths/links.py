"""What each UAV knows: messages from its neighbours over sampled, delayed, lossy links
, and Remark 16's observer for position-only messages.

The exact controller of section 5 reads every neighbour's p_e,j, v_e,j and their first two time
derivatives at the current instant (u_e' and u_e'' of (14) need them, and p_e,j'' needs
u_e,j': information from two hops away). Here each UAV computes only from its own state and
the messages it has received.

**A message** is what UAV j broadcasts about itself at a broadcast time t_k = k / rate, stamped
with t_k. With ``STATE`` messages it carries the jet of its tracking errors (7), as its own
controller computed them at t_k:

    (p_e,j, p_e,j', p_e,j'', v_e,j, v_e,j', v_e,j'')      (18 numbers; (12) gives the rates)

(p_e,j'' and v_e,j'' use u_bar_j', hence u_e,j' and j's own received messages: the two-hop
information is relayed, one message old). With ``POSITION`` messages (Remark 16) it carries
p_e,j only, and the receiver estimates v_e,j with an observer.

**Links.** Each unordered pair {a, b} of A u B gives two directed links, 2p: a <- b and
2p + 1: b <- a. A link delivers broadcast k at t_k + delay unless the packet is lost
(Bernoulli, or a Gilbert-Elliott channel per link) or the pair is out of range. Loss is decided
by a counter-based hash of (seed, link, k), so a run is reproducible whatever the step size.
Range: the pair's link goes down at a broadcast where |rho_a - rho_b| >= radius and comes back
at one where |rho_a - rho_b| < radius - hysteresis; a link that goes down forgets what it held,
so its term leaves (14) for both UAVs until a fresh message arrives.

**Holds**, between messages (the receiver knows the stamp t_k, so tau = t - t_k includes the
delay): zero-order holds every communicated quantity at its value; ``TAYLOR`` extrapolates
x(t) = x + tau x' + tau^2/2 x'' with the consistent derivatives x' + tau x'' and x''. Either
way the receiver's u_e,i is then a function of its own state and time only, and its u_e,i',
u_e,i'' (so omega_d, omega_d') are computed from the held jet: for Taylor they are the exact
derivatives of the u_e,i it applies between messages; for zero-order they are the neighbour's
last reported rates (the held values themselves do not move). At a message R_d jumps.

**Continuous** links (no rate) deliver the jet the neighbour computes at this very instant:
with STATE messages that is the exact controller, by a different road (the sums below run over
directed links, not over edges with Lemma 3's antisymmetry); the tests check the two agree.

**The observer** (POSITION messages), per directed link i <- j, estimates (p_e,j, v_e,j) from
the received y = p_e,j with the kinematics (12) and the neighbour's input u_bar_j unknown:

    p^' = -S(omega_f) p^ + v^ + l1 (y - p^),   v^' = -S(omega_f) v^ + l2 (y - p^).

In inertial coordinates the error z = R_f (p_e,j - p^, v_e,j - v^) obeys z_p' = z_v - l1 z_p,
z_v' = -l2 z_p + R_f u_bar_j: a Luenberger observer of a double integrator, input-to-state
stable with respect to u_bar_j; l1 = 2 lambda, l2 = lambda^2 puts both poles at -lambda. Its
error tends to 0 as the formation converges (u_bar_j -> 0, Proposition 15). The receiver uses

    p_e,j <- y,  p_e,j' <- -S(omega_f) y + v^,  v_e,j <- v^,  v_e,j' <- -S(omega_f) v^
    (and their derivatives, with u_bar_j = 0) in (14) and its derivatives. (Using the observer's
    own rate instead, innovation included, puts l1 l2 times the estimation error into u_e''
    and omega_d': measured on the paper runs, that diverges for every bandwidth tried.)
    The estimate must be fast against the formation: on the social paper run the formation
    converges with bandwidth 30 rad/s and keeps oscillating at 1-10 rad/s
    (docs/communication.md, Remark 16's observer).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .compiler import inline, inner, jit, separate
from .jets import Array
from .model import I64, Model
from .saturation import sigma, sigma_acceleration, sigma_rate
from .vec3 import add, copy_into, cross, dot, neg, scale, sub, vector

STATE, POSITION = 0, 1  # message contents
ZERO_ORDER, TAYLOR = 0, 1  # holds
NO_LOSS, BERNOULLI, GILBERT_ELLIOTT = 0, 1, 2
# the rows of a jet (held or now): p_e, p_e', p_e'', v_e, v_e', v_e''
P0, P1, P2, V0, V1, V2 = range(6)
LOG_SIZE = 100_000  # range switches logged per run at most (the count goes on)
SENT, DELIVERED, LOST, OUT_OF_RANGE = range(4)  # counters


class Network(NamedTuple):
    """The communication settings of a run (everything that does not change along it)."""

    mode: int  # STATE or POSITION
    continuous: int  # 1: no rate, the neighbours' current values (no events)
    period: float  # 1 / rate, s
    hold: int  # ZERO_ORDER or TAYLOR
    delay: float  # s
    loss: int  # NO_LOSS, BERNOULLI or GILBERT_ELLIOTT
    loss_params: Array  # (p, p_good_to_bad, p_bad_to_good, loss_good, loss_bad)
    radius: float  # m (inf: no range limit)
    hysteresis: float  # m
    seed: int
    gain_p: float  # observer l1, 1/s
    gain_v: float  # observer l2, 1/s^2
    pairs: I64  # (P, 2): the unordered pairs of A u B, (a, b) with a < b
    pair_position_edge: I64  # (P,): row of model.position_edges, or -1
    pair_velocity_edge: I64  # (P,): row of model.velocity_edges, or -1
    in_flight: int  # broadcasts kept for delivery: ceil(delay / period) + 2


class Inbox(NamedTuple):
    """What the UAVs know and what is on the air; changes at events, read at evaluations."""

    held: Array  # (L, 6, 3): the last message delivered on each link (rows P0..V2)
    stamp: Array  # (L,): its send time t_k, s (nan: nothing held)
    now: Array  # (L, 6, 3): the neighbour's jet as the receiver sees it at this evaluation
    up: I64  # (P,): 1 while the pair is in range
    channel: I64  # (L,): Gilbert-Elliott state, 0 good, 1 bad
    outbox: Array  # (in_flight, n, 6, 3): broadcasts on the air
    accepted: I64  # (in_flight, L): 1 if that broadcast will be delivered on that link
    observer: Array  # (L, 6): (p^, v^) of the observer on each link
    observer_rate: Array  # (L, 6)
    observer_stage: Array  # (L, 6): the observer's state at an RK4 stage (hybrid.step's work)
    observer_rates: Array  # (4, L, 6): its rate at each stage
    log: Array  # (LOG_SIZE, 3): range switches (t, pair, 1 up / 0 down)
    log_count: I64  # (1,)
    counters: I64  # (4,): messages sent, delivered, lost, out of range (per link)


class Received(NamedTuple):
    """The inputs of one evaluation with messages: the settings, the inbox and the observer
    state of this stage (its rate is written to ``observer_rate``)."""

    net: Network
    inbox: Inbox
    observer: Array  # (L, 6)
    observer_rate: Array  # (L, 6)


def inbox(net: Network, n: int) -> Inbox:
    """An empty inbox: nothing held yet, every pair up, every channel good."""
    links = 2 * len(net.pairs)
    e = np.zeros
    return Inbox(
        held=e((links, 6, 3)),
        stamp=np.full(links, np.nan),
        now=e((links, 6, 3)),
        up=np.ones(len(net.pairs), dtype=np.int64),
        channel=e(links, dtype=np.int64),
        outbox=e((net.in_flight, n, 6, 3)),
        accepted=e((net.in_flight, links), dtype=np.int64),
        observer=e((links, 6)),
        observer_rate=e((links, 6)),
        observer_stage=e((links, 6)),
        observer_rates=e((4, links, 6)),
        log=e((LOG_SIZE, 3)),
        log_count=e(1, dtype=np.int64),
        counters=e(4, dtype=np.int64),
    )


# ---- the random numbers: a counter-based hash, so a run does not depend on its step size -------
@jit
def uniform(seed: int, link: int, k: int, stream: int) -> float:
    """A uniform number in [0, 1) from (seed, link, broadcast k, stream): splitmix64's finaliser
    over a combination of the four (wrapping uint64 arithmetic)."""
    x = (
        np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
        + np.uint64(link) * np.uint64(0xD1B54A32D192ED03)
        + np.uint64(k) * np.uint64(0x8CB92BA72F3D8DD7)
        + np.uint64(stream) * np.uint64(0xABC98388FB8FAC03)
    )
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return float(x >> np.uint64(11)) * (1.0 / 9007199254740992.0)  # 2^-53


@jit
def lost(kind: int, q, seed: int, channel, link: int, k: int) -> bool:
    """Whether broadcast k is lost on ``link`` (loss ``kind``, parameters ``q`` as in
    Network.loss_params). Gilbert-Elliott: the channel (``channel[link]``) first moves (good ->
    bad with p_good_to_bad, bad -> good with p_bad_to_good), then loses the packet with its
    state's loss probability."""
    if kind == BERNOULLI:
        return uniform(seed, link, k, 0) < q[0]
    if kind == GILBERT_ELLIOTT:
        u = uniform(seed, link, k, 1)
        if channel[link] == 0:
            if u < q[1]:
                channel[link] = 1
        elif u < q[2]:
            channel[link] = 0
        loss = q[3] if channel[link] == 0 else q[4]
        return uniform(seed, link, k, 2) < loss
    return False


# ---- events ---------------------------------------------------------------------------------
@separate
@inner
def broadcast(net: Network, inbox: Inbox, k: int, t: float, pos, c) -> None:
    """Broadcast k at t: every UAV puts its jet on the air (from its controller's evaluation
    ``c`` at t); each pair's range state moves with its hysteresis; each link decides whether it
    will deliver the packet."""
    slot = k % net.in_flight
    out = inbox.outbox
    for j in range(len(pos)):
        for a in range(3):
            out[slot, j, P0, a] = c.p_e[j, a]
            out[slot, j, P1, a] = c.p_e_rate[j, a]
            out[slot, j, P2, a] = c.p_e_acceleration[j, a]
            out[slot, j, V0, a] = c.v_e[j, a]
            out[slot, j, V1, a] = c.v_e_rate[j, a]
            out[slot, j, V2, a] = c.v_e_acceleration[j, a]
    for p in range(len(net.pairs)):
        a, b = net.pairs[p, 0], net.pairs[p, 1]
        d = math.sqrt(dot(sub(vector(pos, a), vector(pos, b)), sub(vector(pos, a), vector(pos, b))))
        was = inbox.up[p]
        if was == 1 and d >= net.radius:
            inbox.up[p] = 0
        elif was == 0 and d < net.radius - net.hysteresis:
            inbox.up[p] = 1
        if inbox.up[p] != was:
            if inbox.up[p] == 0:  # out of range: both ends forget, the term leaves (14)
                inbox.stamp[2 * p] = np.nan
                inbox.stamp[2 * p + 1] = np.nan
            count = inbox.log_count[0]
            if count < len(inbox.log):
                inbox.log[count, 0], inbox.log[count, 1], inbox.log[count, 2] = t, p, inbox.up[p]
            inbox.log_count[0] = count + 1
        for link in (2 * p, 2 * p + 1):
            inbox.counters[SENT] += 1
            # the channel moves whether or not in range
            gone = lost(net.loss, net.loss_params, net.seed, inbox.channel, link, k)
            if inbox.up[p] == 0:
                inbox.counters[OUT_OF_RANGE] += 1
                inbox.accepted[slot, link] = 0
            elif gone:
                inbox.counters[LOST] += 1
                inbox.accepted[slot, link] = 0
            else:
                inbox.accepted[slot, link] = 1


@separate
@inner
def deliver(net: Network, inbox: Inbox, k: int) -> None:
    """Broadcast k arrives (at t_k + delay) on every link that accepted it and is still up."""
    slot = k % net.in_flight
    for p in range(len(net.pairs)):
        if inbox.up[p] == 0:
            continue
        for link, sender in ((2 * p, net.pairs[p, 1]), (2 * p + 1, net.pairs[p, 0])):
            if inbox.accepted[slot, link] == 1:
                copy_into(inbox.held[link], inbox.outbox[slot, sender])
                inbox.stamp[link] = k * net.period
                inbox.counters[DELIVERED] += 1


# ---- what the receiver sees at time t ---------------------------------------------------------
@inline
def sender_of(pairs, link: int) -> int:
    """Link 2p is pairs[p, 0] <- pairs[p, 1], link 2p + 1 the other way."""
    return pairs[link // 2, 1 - link % 2]


@inline
def receiver_of(pairs, link: int) -> int:
    return pairs[link // 2, link % 2]


@jit
def hold(net: Network, inbox: Inbox, t: float) -> None:
    """The held STATE messages at time t, into inbox.now: zero-order or Taylor (module doc)."""
    now, held = inbox.now, inbox.held
    for link in range(len(held)):
        tau = t - inbox.stamp[link]
        if net.hold == TAYLOR and math.isfinite(tau):
            for base in (P0, V0):
                for a in range(3):
                    x0, x1 = held[link, base, a], held[link, base + 1, a]
                    x2 = held[link, base + 2, a]
                    now[link, base, a] = x0 + tau * (x1 + 0.5 * tau * x2)
                    now[link, base + 1, a] = x1 + tau * x2
                    now[link, base + 2, a] = x2
        else:
            copy_into(now[link], held[link])


@inner
def observe(net: Network, rx: Received, w_f, dw_f, p_e) -> None:
    """POSITION messages: the neighbour's jet from the received position y and the observer's
    v^ (module doc), and the observer's rate, on every link."""
    inbox, now = rx.inbox, rx.inbox.now
    for link in range(len(now)):
        if net.continuous == 1:
            y = vector(p_e, sender_of(net.pairs, link))
            known = True
        else:
            y = (inbox.held[link, P0, 0], inbox.held[link, P0, 1], inbox.held[link, P0, 2])
            known = math.isfinite(inbox.stamp[link])
        p_hat = (rx.observer[link, 0], rx.observer[link, 1], rx.observer[link, 2])
        v_hat = (rx.observer[link, 3], rx.observer[link, 4], rx.observer[link, 5])
        # the jet the receiver uses: (12) with the estimate v^ and the unknown input u_bar_j
        # taken as 0 (not the observer's own rate, whose innovation term would put l1 l2 times
        # the estimation error into u_e'' and omega_d')
        p1 = add(neg(cross(w_f, y)), v_hat)
        v1 = neg(cross(w_f, v_hat))
        v2 = neg(add(cross(dw_f, v_hat), cross(w_f, v1)))
        p2 = add(neg(add(cross(dw_f, y), cross(w_f, p1))), v1)
        innovation = sub(y, p_hat) if known else (0.0, 0.0, 0.0)
        dp = add(add(neg(cross(w_f, p_hat)), v_hat), scale(net.gain_p, innovation))
        dv = add(neg(cross(w_f, v_hat)), scale(net.gain_v, innovation))
        for a in range(3):
            now[link, P0, a], now[link, P1, a], now[link, P2, a] = y[a], p1[a], p2[a]
            now[link, V0, a], now[link, V1, a], now[link, V2, a] = v_hat[a], v1[a], v2[a]
            rx.observer_rate[link, a] = dp[a]
            rx.observer_rate[link, 3 + a] = dv[a]


@inline
def active(continuous: int, stamp, link: int) -> bool:
    """Whether the receiver has something from the sender: always with continuous links."""
    return continuous == 1 or math.isfinite(stamp[link])


@inline
def link_sigma_jet(order: int, x0, x1, x2, i: int, now, link: int, base: int, k0: float, c: float):
    """Derivative ``order`` of sigma(x_i - x^_j), x^_j the neighbour's value on ``link``."""
    d0 = (x0[i, 0] - now[link, base, 0], x0[i, 1] - now[link, base, 1],
          x0[i, 2] - now[link, base, 2])  # fmt: skip
    if order == 0:
        return sigma(d0, k0, c)
    d1 = (x1[i, 0] - now[link, base + 1, 0], x1[i, 1] - now[link, base + 1, 1],
          x1[i, 2] - now[link, base + 1, 2])  # fmt: skip
    if order == 1:
        return sigma_rate(d0, d1, k0, c)
    d2 = (x2[i, 0] - now[link, base + 2, 0], x2[i, 1] - now[link, base + 2, 1],
          x2[i, 2] - now[link, base + 2, 2])  # fmt: skip
    return sigma_acceleration(d0, d1, d2, k0, c)


@inner
def add_link_sums(
    model: Model, rx: Received, order: int, w_f, dw_f, p0, p1, p2, v0, v1, v2, out
) -> None:
    """Add each UAV's sums of (14) over its received messages, derivative ``order``:
    sum_j a_ij sigma_pij(p_e,i - p^_e,j) + b_ij sigma_vij(v_e,i - v^_e,j), to out.

    Continuous STATE links copy the neighbours' current jet (row ``order``) first; POSITION
    messages run the observer at order 0; sampled STATE links read inbox.now, which
    :func:`hold` filled for this instant."""
    net, inbox = rx.net, rx.inbox
    now = inbox.now
    if net.mode == POSITION:
        if order == 0:
            observe(net, rx, w_f, dw_f, p0)
    elif net.continuous == 1:
        x, v = (p0, v0) if order == 0 else (p1, v1) if order == 1 else (p2, v2)
        for link in range(len(now)):
            j = sender_of(net.pairs, link)
            for a in range(3):
                now[link, P0 + order, a] = x[j, a]
                now[link, V0 + order, a] = v[j, a]
    sp, sv = model.sigma_pe, model.sigma_ve
    continuous, stamp, pairs = net.continuous, inbox.stamp, net.pairs
    pair_a, pair_b = net.pair_position_edge, net.pair_velocity_edge
    for link in range(len(now)):
        if not active(continuous, stamp, link):
            continue
        i, p = receiver_of(pairs, link), link // 2
        e = pair_a[p]
        if e >= 0:
            term = link_sigma_jet(order, p0, p1, p2, i, now, link, P0, sp.k0[e], sp.c[e])
            for a in range(3):
                out[i, a] += term[a]
        e = pair_b[p]
        if e >= 0:
            term = link_sigma_jet(order, v0, v1, v2, i, now, link, V0, sv.k0[e], sv.c[e])
            for a in range(3):
                out[i, a] += term[a]
