"""The Communication folder: what each UAV receives from its neighbours (links.py), edited as
the scenario's ``communication`` section through the same validation as every other edit.

The draft edit is pure (:func:`set_communication`); the folder only turns widget values into
it, and shows the live link legend and whether the live graph is connected.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import viser

from ..session.edits import Draft

MODES = ("ideal", "sampled", "position-only + observer")
HOLDS = {"zero-order": "zero_order", "Taylor": "taylor"}
#: Widget ranges (the scenario models check again, whatever the browser sends).
RATE_RANGE = (1.0, 200.0, 1.0)  # Hz
DELAY_RANGE = (0.0, 2.0, 0.01)  # s
LOSS_RANGE = (0.0, 1.0, 0.01)
BURST_RANGE = (1.0, 50.0, 1.0)  # mean bad-state burst, packets
RANGE_RANGE = (0.0, 100.0, 0.5)  # m (0: no range limit)
HYSTERESIS_RANGE = (0.0, 5.0, 0.1)  # m
BANDWIDTH_RANGE = (1.0, 200.0, 1.0)  # rad/s
SEED_MAX = 10**9
LEGEND = (
    "Links are drawn by state: **green** live, **amber** stale (the older message is more "
    "than 2 / rate old, or none yet), **dark red** dropped (out of range). Ideal links: the graph "
    "colours of *Graphs*."
)


def set_communication(
    draft: Draft,
    mode: str,
    rate: float,
    hold: str,
    delay: float,
    loss: float,
    burst: float,
    radius: float,
    hysteresis: float,
    bandwidth: float,
    seed: int,
    continuous: bool = False,
) -> Draft:
    """The draft with this communication section (``mode`` one of MODES): ``ideal`` removes it;
    ``sampled`` sets state messages at ``rate`` Hz; ``position-only + observer`` sets position
    messages, at ``rate`` Hz or (``continuous``) continuously. ``loss`` > 0 is Bernoulli
    for a mean ``burst`` of 1 packet, else a Gilbert-Elliott channel with that mean loss and
    burst; ``radius`` > 0 limits the range. Links other than ideal need the rk4 integrator."""
    out = dict(draft)
    if mode == "ideal":
        out["communication"] = None
        return out
    if mode not in MODES:
        raise ValueError(f"communication mode {mode!r}: one of {', '.join(MODES)}")
    position = mode == MODES[2]
    sampled = not (position and continuous)
    section: dict[str, Any] = {
        "messages": "position" if position else "state",
        "rate": float(rate) if sampled else None,
        "hold": "zero_order" if position else hold,
        "observer": {"bandwidth": float(bandwidth)},
        "seed": int(seed),
    }
    if sampled:
        section["delay"] = float(delay)
        if loss > 0:
            if burst <= 1.0:
                section["loss"] = {"kind": "bernoulli", "p": float(loss)}
            else:
                # mean loss = p_gb / (p_gb + p_bg) with loss_bad = 1, loss_good = 0
                p_bg = 1.0 / burst
                p_gb = min(1.0, loss * p_bg / max(1e-9, 1.0 - loss))
                section["loss"] = {
                    "kind": "gilbert_elliott",
                    "p_good_to_bad": p_gb,
                    "p_bad_to_good": p_bg,
                    "loss_good": 0.0,
                    "loss_bad": 1.0,
                }
        if radius > 0:
            section["range"] = {"radius": float(radius), "hysteresis": float(hysteresis)}
    out["communication"] = section
    out["integrator"] = {**(draft.get("integrator") or {}), "method": "rk4"}
    return out


def mode_of(draft: Draft) -> str:
    c = draft.get("communication")
    if not c or (c.get("messages", "state") == "state" and c.get("rate") is None):
        return MODES[0]
    return MODES[2] if c.get("messages") == "position" else MODES[1]


class CommunicationPanel:
    """The folder's widgets; ``edit`` is the panel's draft edit (session.edit for every fleet)
    and ``handler`` makes a control's handler (gui.ControlPanel._handler: the callback gets the
    message, gui.Received)."""

    def __init__(
        self,
        gui: viser.GuiApi,
        edit: Callable[[Callable[[Draft], Draft]], None],
        handler: Callable[[Callable[[Any], None]], Callable[[Any], Any]],
    ) -> None:
        self.edit = edit
        with gui.add_folder("Communication", expand_by_default=False):
            gui.add_markdown(
                "What each UAV receives from its neighbours: messages at a rate, late, lost, "
                "or only within radio range; or positions only, velocities from an observer "
                "(Remark 16)."
            )
            self.mode = gui.add_dropdown("Links", MODES, initial_value=MODES[0])
            self.continuous = gui.add_checkbox("Positions continuously (no rate)", True)
            self.rate = gui.add_slider("Rate (Hz)", *RATE_RANGE, 50.0)
            self.hold = gui.add_dropdown("Hold", tuple(HOLDS), initial_value="zero-order")
            self.delay = gui.add_slider("Delay (s)", *DELAY_RANGE, 0.0)
            self.loss = gui.add_slider("Packet loss", *LOSS_RANGE, 0.0)
            self.burst = gui.add_slider("Mean burst (packets)", *BURST_RANGE, 1.0)
            self.radius = gui.add_slider("Range (m, 0: none)", *RANGE_RANGE, 0.0)
            self.hysteresis = gui.add_slider("Hysteresis (m)", *HYSTERESIS_RANGE, 0.0)
            self.bandwidth = gui.add_slider("Observer bandwidth (rad/s)", *BANDWIDTH_RANGE, 30.0)
            self.seed = gui.add_number("Loss seed", 0, min=0, max=SEED_MAX, step=1)
            self.legend = gui.add_markdown(LEGEND)
            self.live = gui.add_markdown("")
        self.widgets = (
            self.mode, self.continuous, self.rate, self.hold, self.delay, self.loss,
            self.burst, self.radius, self.hysteresis, self.bandwidth, self.seed,
        )  # fmt: skip
        for w in self.widgets:
            w.on_update(handler(self.apply))
        self._enable(MODES[0])

    def apply(self, received: Any) -> None:
        """The section from the widgets, with the value ``received`` (a gui.Received) sent."""
        value = received.value_of
        values = dict(
            mode=value(self.mode), rate=float(value(self.rate)), hold=HOLDS[value(self.hold)],
            delay=float(value(self.delay)), loss=float(value(self.loss)),
            burst=float(value(self.burst)), radius=float(value(self.radius)),
            hysteresis=float(value(self.hysteresis)), bandwidth=float(value(self.bandwidth)),
            seed=int(value(self.seed)), continuous=bool(value(self.continuous)),
        )  # fmt: skip
        self._enable(values["mode"])
        self.edit(lambda d: set_communication(d, **values))

    def _enable(self, mode: str) -> None:
        ideal, position = mode == MODES[0], mode == MODES[2]
        for w in self.widgets[1:]:
            w.disabled = ideal
        self.hold.disabled = ideal or position
        self.bandwidth.disabled = not position
        self.continuous.disabled = not position

    def sync(self, draft: Draft, set_value: Callable[[Any, Any], None]) -> None:
        """Widgets from the draft (a preset or a loaded file); ``set_value`` is the panel's
        ``show_value``."""
        mode = mode_of(draft)
        set_value(self.mode, mode)
        c = draft.get("communication") or {}
        set_value(self.continuous, c.get("rate") is None)
        if c.get("rate"):
            set_value(self.rate, min(max(float(c["rate"]), RATE_RANGE[0]), RATE_RANGE[1]))
        if c.get("hold"):
            set_value(self.hold, "Taylor" if c["hold"] == "taylor" else "zero-order")
        set_value(self.delay, min(float(c.get("delay") or 0.0), DELAY_RANGE[1]))
        loss = c.get("loss") or {}
        if loss.get("kind") == "bernoulli":
            set_value(self.loss, float(loss["p"]))
            set_value(self.burst, 1.0)
        elif loss.get("kind") == "gilbert_elliott":
            g, b = loss["p_good_to_bad"], loss["p_bad_to_good"]
            bad = g / (g + b)
            mean = (1 - bad) * loss.get("loss_good", 0.0) + bad * loss.get("loss_bad", 1.0)
            set_value(self.loss, round(mean, 2))
            set_value(self.burst, min(max(1.0 / b, BURST_RANGE[0]), BURST_RANGE[1]))
        else:
            set_value(self.loss, 0.0)
        r = c.get("range") or {}
        set_value(self.radius, min(float(r.get("radius", 0.0)), RANGE_RANGE[1]))
        set_value(self.hysteresis, min(float(r.get("hysteresis", 0.0)), HYSTERESIS_RANGE[1]))
        obs = c.get("observer") or {}
        set_value(self.bandwidth, min(float(obs.get("bandwidth", 30.0)), BANDWIDTH_RANGE[1]))
        set_value(self.seed, int(c.get("seed", 0)))
        self._enable(mode)

    def show_live(self, states: Any, connected: bool | None) -> None:
        """The live line: how many links are live, stale, dropped; the graph's connectivity."""
        if states is None:
            text = ""
        else:
            counts = [int((states == k).sum()) for k in range(3)]
            graph = "connected" if connected else "**disconnected** (Assumption 8 fails)"
            text = (
                f"Now: {counts[0]} live, {counts[1]} stale, {counts[2]} dropped; live graph {graph}"
            )
        if self.live.content != text:
            self.live.content = text
