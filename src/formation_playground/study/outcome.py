"""One simulation as a flat row of numbers: what the sweep and Monte Carlo tables hold.

A run that diverges (``DivergenceError``: e.g. the desired thrust direction leaving f_d3 > 0
with a linear σ) is a result, not a crash: its row has ``status = "diverged"`` with the time,
the UAV (``failure_uav`` and ``min_thrust_uav`` count from 1, as "UAV k" everywhere) and the
reason, and empty metrics. A run refused before it starts (its results would not fit in memory,
or it needs too many steps) has ``status = "failed"`` and the reason. So is a run that stalls
(``status = "timeout"``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..errors import BudgetError, DivergenceError
from ..results.result import Result
from ..scenario.guarantee import Certificate, certify
from ..scenario.scenario import Scenario
from ..simulation import simulate
from . import DEFAULT_TIMEOUT
from .store import Row

#: Columns of an outcome row, in table order (``seconds``, the wall time, is kept in the
#: results file only: it differs from machine to machine, the tables must not).
COLUMNS = (
    "status",
    "failure_time",
    "failure_uav",
    "failure_reason",
    "formation_time",
    "tracking_time",
    "social",
    "min_thrust",
    "min_thrust_uav",
    "thrust_positive",
    "min_epsilon",
    "certified",
    "max_error",
    "final_error",
    "final_attitude_error_deg",
)


# ---- a row as the results file must hold it (store.py: a resumed batch trusts no other) -----
Seconds = Annotated[float, Field(ge=0)]  # finite (allow_inf_nan=False below) and not negative
UavNumber = Annotated[int, Field(ge=1)]  # "UAV k", from 1


class OutcomeRow(BaseModel):
    """An outcome row: JSON types exactly (strict: no "1" for 1, no true for a number), every
    number finite (min_epsilon may be -inf: no floor), and the fields its status implies."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    status: Literal["ok", "diverged", "timeout", "failed"]
    failure_time: Seconds | None
    failure_uav: UavNumber | None
    failure_reason: str | None
    formation_time: Seconds | None
    tracking_time: Seconds | None
    social: Seconds | None
    min_thrust: float | None
    min_thrust_uav: UavNumber | None
    thrust_positive: bool | None
    # None for a Monte Carlo draw that is not a valid scenario (nothing to certify)
    min_epsilon: Annotated[float, Field(allow_inf_nan=True)] | None
    certified: bool | None
    max_error: Seconds | None  # m, like the two below: non-negative and finite
    final_error: Seconds | None
    final_attitude_error_deg: Annotated[Seconds, Field(le=180)] | None
    seconds: Seconds | None = None  # wall time (not in a row refused before it was drawn)
    timeout: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> OutcomeRow:
        eps = self.min_epsilon
        if eps is not None and (eps != eps or eps == float("inf")):  # NaN, +inf
            raise ValueError("min_epsilon must be a finite number or -inf")
        if self.status != "failed" and (eps is None or self.certified is None):
            raise ValueError(f"status {self.status} without min_epsilon and certified")
        needs = {
            "ok": ("social", "min_thrust", "min_thrust_uav", "thrust_positive", "max_error",
                   "final_error", "final_attitude_error_deg"),
            "diverged": ("failure_time", "failure_reason"),
            "timeout": ("failure_reason", "timeout"),
            "failed": ("failure_reason",),
        }[self.status]  # fmt: skip
        missing = [name for name in needs if getattr(self, name) is None]
        if missing:
            raise ValueError(f"status {self.status} without {', '.join(missing)}")
        return self


def check_with(model: type[BaseModel], row: object) -> None:
    """ValueError naming the first bad field unless ``row`` validates as ``model``."""
    try:
        model.model_validate(row)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        raise ValueError(f"{where + ': ' if where else ''}{err['msg']}") from None


def check_row(row: Row) -> None:
    """ValueError (the reason) unless ``row`` is an outcome row (the results file's check)."""
    check_with(OutcomeRow, row)


def attitude_angle_deg(r: np.ndarray) -> np.ndarray:
    """Rotation angle of each R (..., 3, 3), in degrees: 0 at R = I, 180 upside down."""
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.degrees(np.arccos(cos))


class RunTimeoutError(RuntimeError):
    """A run that returned no result within its wall-time limit."""


def _call_with_timeout(fn: Callable[[], Result], timeout: float | None) -> Result:
    """``fn()``, or RunTimeoutError after ``timeout`` seconds of wall time.

    The run goes in a daemon thread: a stalled compiled kernel cannot be interrupted, but a
    daemon thread does not keep its process alive, and the caller gets its answer on time.
    (The stalled thread keeps one core busy until its process ends.)
    """
    if timeout is None:
        return fn()
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["result"] = fn()
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=target, name="simulate", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        raise RunTimeoutError(f"no result after {timeout:g} s of wall time")
    if "error" in box:
        raise box["error"]
    return box["result"]


def simulate_row(
    scenario: Scenario,
    timeout: float | None = DEFAULT_TIMEOUT,
    certificate: Certificate | None = None,
) -> Row:
    """Run ``scenario`` and summarise it; never raises for a diverging or stalled run.

    ``status`` is ``ok``, ``diverged`` (DivergenceError: time, UAV, reason) or ``timeout``
    (no result within ``timeout`` s of wall time; recorded with that limit in ``timeout``).
    ``certificate``: the scenario's, if known (certify samples the reference).
    """
    cert = certify(scenario) if certificate is None else certificate
    row: Row = dict.fromkeys(COLUMNS)
    row["min_epsilon"] = float(np.min(cert.epsilon))
    row["certified"] = cert.certified
    start = time.perf_counter()
    try:
        result = _call_with_timeout(lambda: simulate(scenario, certificate=cert), timeout)
    except RunTimeoutError as exc:
        row.update(status="timeout", failure_reason=str(exc), timeout=timeout)
    except BudgetError as exc:  # refused (memory, steps): recorded, the batch goes on
        row.update(status="failed", failure_reason=str(exc))
    except DivergenceError as exc:
        row.update(
            status="diverged",
            failure_time=float(exc.t),
            failure_uav=int(exc.uav) + 1 if exc.uav >= 0 else None,  # "UAV k", 1-based
            failure_reason=exc.reason,
            thrust_positive=False,
        )
    else:
        m = result.metrics
        min_thrust = np.asarray(m.min_thrust)
        row.update(
            status="ok",
            formation_time=m.formation_time,
            tracking_time=m.tracking_time,
            social=m.social,
            min_thrust=float(min_thrust.min()),
            min_thrust_uav=int(min_thrust.argmin()) + 1,  # 1-based
            thrust_positive=bool(min_thrust.min() > 0),
            max_error=float(max(m.max_error)),
            final_error=float(max(m.final_error)),
            final_attitude_error_deg=float(attitude_angle_deg(result.attitude_error[-1]).max()),
        )
    row["seconds"] = time.perf_counter() - start
    return row
