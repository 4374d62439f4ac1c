"""The guarantee panel's text: which hypotheses of Proposition 15 hold (pure, markdown)."""

from __future__ import annotations

import numpy as np

from formation_playground import Certificate

REMARK_16 = (
    "Honest note (Remark 16): the exact controller needs **two-hop** information. "
    "UAV i's ü_e,i uses ḟ_j of its neighbours, which needs u̇_e of *their* neighbours."
)


def _mark(ok: bool) -> str:
    return "✓" if ok else "✗ **fails**"  # plain glyphs: emoji fonts are often missing


def _uavs(mask: np.ndarray) -> str:
    """1-based UAV numbers where mask is False (the GUI labels UAVs from 1)."""
    bad = [str(i + 1) for i in np.flatnonzero(~mask)]
    return "all" if not bad else ", ".join(bad)


def verdict(cert: Certificate) -> str:
    """One plain line: certified, or not certified and why (UAVs numbered from 1)."""
    if cert.certified:
        return "**Certified**: every hypothesis of Proposition 15 holds."
    reasons = []
    if not cert.position_graph_connected:
        reasons.append("position graph A not connected")
    if not cert.velocity_graph_connected:
        reasons.append("velocity graph B not connected")
    if not cert.alpha_sum_positive:
        reasons.append("Σα = 0")
    if not cert.beta_sum_positive:
        reasons.append("Σβ = 0")
    if not cert.k_distinct.all():
        reasons.append(f"k not distinct for UAV {_bad(cert.k_distinct)}")
    if not cert.K_omega_positive.all():
        reasons.append(f"K_ω not positive for UAV {_bad(cert.K_omega_positive)}")
    sat = cert.saturation_ok
    if not sat.all():
        reasons.append(f"saturation bound fails for UAV {_bad(sat)}")
    if cert.communication:
        reasons.append("the links are not ideal")
    return "**Not certified** (" + "; ".join(reasons) + "). Not certified ≠ unstable."


def _bad(mask: np.ndarray) -> str:
    return ", ".join(str(i + 1) for i in np.flatnonzero(~mask))


def markdown(cert: Certificate, max_rows: int = 12, disconnected: bool | None = None) -> str:
    """The full panel: each hypothesis with a mark, the saturation check per UAV, the verdict."""
    lines = [
        verdict(cert),
        "",
        f"- {_mark(cert.position_graph_connected)} position graph A connected",
        f"- {_mark(cert.velocity_graph_connected)} velocity graph B connected",
        f"- {_mark(cert.alpha_sum_positive)} Σα > 0",
        f"- {_mark(cert.beta_sum_positive)} Σβ > 0",
        f"- {_mark(bool(cert.k_distinct.all()))} k1, k2, k3 distinct and positive",
        f"- {_mark(bool(cert.K_omega_positive.all()))} K_ω > 0",
        f"- {_mark(bool(cert.saturation_ok.all()))} saturation bound D_i < f_r,min/m_i "
        f"(fails: {_bad(cert.saturation_ok) or 'none'})",
        "",
        "| UAV | D_i | f_r,min/m | ε_i (N) | |",
        "|---|---|---|---|---|",
    ]
    n = len(cert.demand)
    for i in range(min(n, max_rows)):
        d = "∞" if np.isinf(cert.demand[i]) else f"{cert.demand[i]:.3g}"
        eps = "–" if not np.isfinite(cert.epsilon[i]) else f"{cert.epsilon[i]:.3g}"
        lines.append(
            f"| {i + 1} | {d} | {cert.capacity[i]:.3g} | {eps} | {_mark(cert.saturation_ok[i])} |"
        )
    if n > max_rows:
        lines.append(f"| … {n - max_rows} more | | | | |")
    lines += communication_lines(cert, disconnected)
    lines += ["", REMARK_16]
    return "\n".join(lines)


def communication_lines(cert: Certificate, disconnected: bool | None = None) -> list[str]:
    """The hypotheses the links break (none for ideal links) and, with range-limited links,
    whether the live graph is connected now (``disconnected``: None when not known)."""
    if not cert.communication:
        return ["", f"- {_mark(True)} ideal links: each UAV reads its neighbours' exact values"]
    lines = ["", "**Links** (not the paper's ideal exchange):"]
    lines += [f"- {_mark(False)} {reason}" for reason in cert.communication]
    if disconnected is not None:
        lines.append(
            f"- {_mark(not disconnected)} live graph "
            + ("**disconnected now**" if disconnected else "connected now")
        )
    lines.append(
        "- still guaranteed: f_i ≥ ε_i where the saturation check passes (|u_e,i| ≤ D_i "
        "whatever the messages say); convergence is not"
    )
    return lines
