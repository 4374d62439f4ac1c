"""The Gains folder: α and β of (14) for every UAV or the selected one, its mass, the fleet's
size, K_ω and k of (20), and one σ for every term of (14).

α, β, K_ω, k and σ take the short path: one GainChange, straight to the running simulation
(``Session.set_gains``), without validating the whole scenario or sampling a new reference.
The count and the mass are edits, validated first (``Session.edit``). In compare mode α, β and
α_i, β_i apply to the fleet chosen here, everything else to every fleet.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import viser
from pydantic import ValidationError

from formation_playground import GainChange
from formation_playground.errors import format_errors

from ..session import edits
from ..session.edits import Draft
from ..session.session import Session
from . import inputs
from .controls import Controls, Received, clip

#: Widget ranges: the widgets offer no value outside them (the models check again).
GAIN_RANGE = (0.0, 10.0, 0.01)
MASS_RANGE = (0.1, 10.0, 0.05)
K_RANGE = (0.05, 5.0, 0.05)
K_OMEGA_RANGE = (0.05, 10.0, 0.05)
SIGMA_RANGE = (0.05, 10.0, 0.05)


class GainsPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        session: Session,
        controls: Controls,
        *,
        edit: Callable[..., None],
        on_rejected: Callable[[str], None],
        on_fleet: Callable[[int], None],
    ) -> None:
        """``edit(change, fleet=...)``: a validated edit of the settings; ``on_rejected(text)``
        a gain refused; ``on_fleet(k)``: the user chose fleet k (compare mode): the panel
        shows its settings, then sets :attr:`fleet` (a slider moved meanwhile edits it from
        the value it shows)."""
        self.session, self.controls = session, controls
        self.edit, self.on_rejected, self.on_fleet = edit, on_rejected, on_fleet
        self.fleet = 0  # the fleet α, β and α_i, β_i edit (compare mode)
        self.n = 0  # UAVs the Selected UAV list offers
        lo, hi, st = GAIN_RANGE
        with gui.add_folder("Gains"):
            self.fleet_choice = None
            if session.compare:
                titles = self.titles()
                gui.add_markdown(
                    "α, β and α_i, β_i apply to the **fleet** chosen here; every other "
                    "setting applies to all fleets, so they stay comparable."
                )
                self.fleet_choice = gui.add_dropdown("Fleet", titles, initial_value=titles[0])
            self.alpha_all = gui.add_slider("α (all UAVs)", lo, hi, st, 1.0)
            self.beta_all = gui.add_slider("β (all UAVs)", lo, hi, st, 1.0)
            self.count = gui.add_slider("UAV count", edits.MIN_UAVS, edits.MAX_UAVS, 1, 1)
            self.selected = gui.add_dropdown("Selected UAV", ("1",), initial_value="1")
            self.alpha_one = gui.add_slider("α_i (selected)", lo, hi, st, 1.0)
            self.beta_one = gui.add_slider("β_i (selected)", lo, hi, st, 1.0)
            self.mass_one = gui.add_slider("mass_i (kg, selected)", *MASS_RANGE, 1.0)
            self.K_omega = gui.add_slider("K_ω (× I)", *K_OMEGA_RANGE, 1.0)
            self.k = [gui.add_slider(f"k{j + 1}", *K_RANGE, 1.0) for j in range(3)]
            self.sigma_kind = gui.add_dropdown(
                "σ kind", ("bounded", "linear"), initial_value="bounded"
            )
            self.sigma_k0 = gui.add_slider("σ k0 (slope at 0)", *SIGMA_RANGE, 1.0)
            self.sigma_kinf = gui.add_slider("σ k∞ (bound)", *SIGMA_RANGE, 1.0)
        h = controls.handler
        if self.fleet_choice is not None:
            self.fleet_choice.on_update(h(lambda e: self._choose_fleet(e.value)))
        self.alpha_all.on_update(h(lambda e: self._set_all("alpha", e.value)))
        self.beta_all.on_update(h(lambda e: self._set_all("beta", e.value)))
        self.alpha_one.on_update(
            h(lambda e: self._set_gains(self.fleet, uav=self.selected_uav(), alpha=e.value))
        )
        self.beta_one.on_update(
            h(lambda e: self._set_gains(self.fleet, uav=self.selected_uav(), beta=e.value))
        )
        self.mass_one.on_update(h(self._set_mass))
        self.count.on_update(h(lambda e: self.edit(lambda d: edits.resize(d, int(e.value)))))
        self.selected.on_update(h(lambda e: self.sync_selected(session.draft(self.fleet))))
        self.K_omega.on_update(h(lambda e: self._set_gains(None, K_omega=(e.value,) * 3)))
        for box in self.k:
            box.on_update(h(lambda e: self._set_gains(None, k=self._k_values(e))))
        for w in (self.sigma_kind, self.sigma_k0, self.sigma_kinf):
            w.on_update(h(self._set_sigma))

    def selected_uav(self) -> int:
        """The Selected UAV, 0-based."""
        try:
            k = inputs.uav_index(self.selected.value, max(self.n, 1))
        except inputs.InputRejectedError:  # never from the page (inputs.py refuses it first)
            k = 0
        return max(0, min(self.n - 1, k))

    # ---- the page's values -------------------------------------------------------------------
    def _set_gains(self, fleet: int | None, **values: Any) -> None:
        """One GainChange to the running simulation of ``fleet`` (None: every fleet)."""
        try:
            change = GainChange.model_validate(values)
        except ValidationError as exc:
            self.on_rejected(format_errors(exc, "settings", what="gain"))
            return
        self.session.set_gains(change, fleet=fleet)

    def _set_all(self, field: str, value: float) -> None:
        self._set_gains(self.fleet, **{field: value})
        self.controls.show(
            self.alpha_one if field == "alpha" else self.beta_one, clip(value, GAIN_RANGE)
        )

    def _set_mass(self, received: Received) -> None:
        i, value = self.selected_uav(), received.value
        self.edit(lambda d: edits.set_uav_field(d, i, "mass", value))

    def _k_values(self, received: Received) -> tuple[float, float, float]:
        k1, k2, k3 = (received.value_of(box) for box in self.k)
        return (k1, k2, k3)

    def _set_sigma(self, received: Received) -> None:
        kind = received.value_of(self.sigma_kind)
        self.sigma_kinf.disabled = kind == "linear"
        k0, kinf = received.value_of(self.sigma_k0), received.value_of(self.sigma_kinf)
        try:
            change = edits.sigma_change(kind, k0, kinf)
        except ValueError as exc:
            self.on_rejected(str(exc))
            return
        self.session.set_gains(change)

    def _choose_fleet(self, title: str) -> None:
        # The page sends the option's text; the titles follow the fleets' gains, so the
        # option is looked up among the titles the dropdown offers now.
        assert self.fleet_choice is not None
        options = tuple(self.fleet_choice.options)
        if title in options:
            self.on_fleet(options.index(title))  # it shows that fleet, then sets self.fleet

    def titles(self) -> tuple[str, ...]:
        """Every fleet's name from its current gains, in fleet order."""
        return tuple(self.session.fleet_title(k) for k in range(self.session.fleet_count))

    def show_titles(self) -> None:
        """The Fleet dropdown names each fleet by its current gains; the chosen one stays
        chosen under its new name."""
        if self.fleet_choice is None:
            return
        titles = self.titles()
        if tuple(self.fleet_choice.options) != titles:
            self.fleet_choice.options = titles
        self.controls.show(self.fleet_choice, titles[self.fleet])

    # ---- showing the settings ------------------------------------------------------------------
    def sync(self, draft: Draft, structure: bool = False) -> None:
        """Show ``draft``'s gains; with ``structure`` (or a new count), the UAV list too."""
        show = self.controls.show
        n = edits.n_uavs(draft)
        show(self.count, n)
        if structure or n != self.n:
            self.n = n
            self.selected.options = tuple(str(i + 1) for i in range(n))
            if int(self.selected.value) > n:
                self.selected.value = "1"
        alphas = {u["alpha"] for u in draft["uavs"]}
        betas = {u["beta"] for u in draft["uavs"]}
        if len(alphas) == 1:
            show(self.alpha_all, clip(alphas.pop(), GAIN_RANGE))
        if len(betas) == 1:
            show(self.beta_all, clip(betas.pop(), GAIN_RANGE))
        c = draft["controller"]
        for box, value in zip(self.k, c["k"], strict=True):
            show(box, clip(value, K_RANGE))
        K = np.asarray(c["K_omega"], dtype=float)
        show(self.K_omega, clip(float(np.mean(np.diag(K) if K.ndim == 2 else K)), K_OMEGA_RANGE))
        sigma = c["sigma"]
        show(self.sigma_kind, sigma["kind"])
        show(self.sigma_k0, clip(sigma["k0"], SIGMA_RANGE))
        if sigma["kind"] == "bounded":
            show(self.sigma_kinf, clip(sigma["kinf"], SIGMA_RANGE))
        self.sigma_kinf.disabled = sigma["kind"] == "linear"
        self.sync_selected(draft)

    def sync_selected(self, draft: Draft) -> None:
        i = self.selected_uav()
        if i >= edits.n_uavs(draft):
            return
        u = draft["uavs"][i]
        show = self.controls.show
        show(self.alpha_one, clip(u["alpha"], GAIN_RANGE))
        show(self.beta_one, clip(u["beta"], GAIN_RANGE))
        show(self.mass_one, clip(u["mass"], MASS_RANGE))
