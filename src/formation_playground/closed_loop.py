"""The closed loop: references (6), controller (14)-(20) and dynamics (5) at one state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import backend
from .controller import Control, Gains, control
from .dynamics import StateRate, rate
from .formation import FrameJet
from .reference import Reference, ReferenceModel
from .state import Plant, State


@dataclass(frozen=True)
class Model:
    """Everything that does not change along a run: the plant, the gains and the references."""

    plant: Plant
    gains: Gains
    reference: ReferenceModel

    @property
    def n(self) -> int:
        return len(self.plant.mass)


@dataclass(frozen=True)
class Evaluation:
    frame: FrameJet
    reference: Reference
    control: Control
    rate: StateRate


def evaluate(model: Model, state: State) -> Evaluation:
    if backend.fast():
        from . import kernel_bridge

        return kernel_bridge.evaluate(model, state)
    frame = model.reference.frame(state.t)
    ref = model.reference.at(state.t, frame)
    # Outside the controller's domain (f_d3 -> -1) the formulas produce inf/nan; check() turns
    # that into a DivergenceError, so numpy's warnings would only be noise.
    with np.errstate(divide="ignore", invalid="ignore"):
        ctrl = control(state, ref, frame, model.plant, model.gains)
    return Evaluation(frame, ref, ctrl, rate(state, ctrl.thrust, ctrl.torque, model.plant))


#: The reason given when DOP853's step falls below the spacing of floating-point numbers (as
#: scipy's message says): the solution is blowing up or the tolerances cannot be met.
STEP_TOO_SMALL_REASON = (
    "DOP853's step fell below the spacing of floating-point numbers (the run is blowing up, "
    "or rtol/atol cannot be met: loosen integrator.rtol/atol or use method rk4)"
)


class DivergenceError(RuntimeError):
    """The run left the region where the controller is defined; it was stopped, not returned."""

    def __init__(self, t: float, uav: int, reason: str) -> None:
        # ``uav`` is the 0-based index (-1: not one UAV's fault); the message says "UAV k",
        # 1-based, as the GUI and the paper count.
        self.t, self.uav, self.reason = t, uav, reason
        who = f", UAV {uav + 1}" if uav >= 0 else ""
        super().__init__(f"run diverged at t = {t:.4f} s{who}: {reason}")


def check(state: State, ctrl: Control | None) -> None:
    """Raise DivergenceError for a non-finite state or a thrust direction with f_d,3 <= 0.

    Proposition 15's saturation bound keeps f_d,3 > 0; without it (a linear sigma, say) the
    desired thrust can point upwards relative to the reference, where (17b) is no longer the
    controller of the paper and soon singular.
    """
    bad = ~(
        np.isfinite(state.position).all(-1)
        & np.isfinite(state.velocity).all(-1)
        & np.isfinite(state.attitude).all((-2, -1))
        & np.isfinite(state.angular_velocity).all(-1)
    )
    if bad.any():
        raise DivergenceError(state.t, int(np.argmax(bad)), "state is not finite")
    if ctrl is None:
        return
    f3 = ctrl.thrust_direction[:, 2]
    bad = ~np.isfinite(f3) | (f3 <= 0.0) | ~np.isfinite(ctrl.torque).all(-1)
    if bad.any():
        i = int(np.argmax(bad))
        raise DivergenceError(
            state.t, i, f"thrust direction left the half-space f_d3 > 0 (f_d3 = {f3[i]:.3g})"
        )
