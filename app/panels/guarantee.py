"""The Guarantee folder: which hypotheses of Proposition 15 hold (``Certificate.hypotheses``,
the one place they are worded), per fleet in compare mode, with the saturation check per UAV."""

from __future__ import annotations

import numpy as np
import viser

from formation_playground import Certificate

from ..session.session import Session

FOLDER = "Guarantee (Proposition 15)"
REMARK_16 = (
    "Honest note (Remark 16): the exact controller needs **two-hop** information. "
    "UAV i's ü_e,i uses ḟ_j of its neighbours, which needs u̇_e of *their* neighbours."
)


def _mark(ok: bool) -> str:
    return "✓" if ok else "✗ **fails**"  # plain glyphs: emoji fonts are often missing


def _numbers(uavs: tuple[int, ...]) -> str:
    return ", ".join(str(i + 1) for i in uavs)  # the GUI counts UAVs from 1


def verdict(cert: Certificate) -> str:
    """One plain line: certified, or not certified and why (UAVs numbered from 1)."""
    failed = [h for h in cert.hypotheses() if not h.holds]
    if not failed:
        return "**Certified**: every hypothesis of Proposition 15 holds."
    reasons = [h.broken + (f" for UAV {_numbers(h.uavs)}" if h.uavs else "") for h in failed]
    return "**Not certified** (" + "; ".join(reasons) + "). Not certified ≠ unstable."


def markdown(cert: Certificate, max_rows: int = 12, disconnected: bool | None = None) -> str:
    """The full panel: each hypothesis with a mark, the saturation check per UAV, the verdict."""
    *gains, _links = cert.hypotheses()  # the links: communication_lines, below
    lines = [verdict(cert), ""]
    for h in gains:
        fails = f" (fails: {_numbers(h.uavs) or 'none'})" if h.name.startswith("saturation") else ""
        lines.append(f"- {_mark(h.holds)} {h.name}{fails}")
    lines += ["", "| UAV | D_i | f_r,min/m | ε_i (N) | |", "|---|---|---|---|---|"]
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


class GuaranteePanel:
    def __init__(self, gui: viser.GuiApi, session: Session) -> None:
        self.session = session
        #: Range-limited links: whether the live graph is disconnected now (None: not known).
        self.disconnected: bool | None = None
        self.folder = gui.add_folder(FOLDER, expand_by_default=False)
        with self.folder:
            self.guarantee_md = gui.add_markdown(self.text(0))

    def text(self, fleet: int) -> str:
        """One fleet's panel; in compare mode every fleet's verdict first, then ``fleet``'s."""
        session = self.session
        if not session.compare:
            return markdown(session.certificate, disconnected=self.disconnected)
        lines = [
            f"- **{session.fleet_title(k)}**: {verdict(session.fleet_certificate(k))}"
            for k in range(session.fleet_count)
        ]
        detail = markdown(session.fleet_certificate(fleet))
        title = session.fleet_title(fleet)
        return "\n".join([*lines, "", f"Details for *{title}*:", "", detail])

    def show(self, fleet: int) -> None:
        text = self.text(fleet)
        if self.guarantee_md.content != text:
            self.guarantee_md.content = text
