"""A headless run's result: its arrays over time (names that are a public contract), its
metrics, and the npz it is saved as."""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from .. import files
from ..engine.state import State
from ..errors import DivergenceError
from ..maths.jets import Array
from ..maths.model import Evaluation, Recording
from ..maths.model import recording as recording_arrays
from ..scenario.guarantee import Certificate, certify
from ..scenario.scenario import Scenario
from . import metrics

if TYPE_CHECKING:
    from matplotlib.figure import Figure


#: Arrays of a Result, in the order they are written; the names are a public contract.
ARRAYS = (
    "t",
    "position",
    "velocity",
    "attitude",
    "angular_velocity",
    "attitude_error",
    "thrust",
    "torque",
    "p_e",
    "v_e",
    "reference_position",
    "reference_attitude",
    "formation_position",
    "formation_attitude",
)


@dataclass
class Result:
    """Arrays over time (T samples, n UAVs) and the run's metrics.

    t (T,); position, velocity (inertial), angular_velocity (body), p_e, v_e,
    reference_position: (T, n, 3); attitude, attitude_error (R~ of (19)), reference_attitude:
    (T, n, 3, 3); thrust (T, n); torque (T, n, 3); formation_position (T, 3);
    formation_attitude (T, 3, 3).
    """

    scenario: Scenario
    t: Array
    position: Array
    velocity: Array
    attitude: Array
    angular_velocity: Array
    attitude_error: Array
    thrust: Array
    torque: Array
    p_e: Array
    v_e: Array
    reference_position: Array
    reference_attitude: Array
    formation_position: Array
    formation_attitude: Array
    metrics: metrics.Metrics
    stats: dict[str, float] = field(default_factory=dict)

    def arrays(self) -> dict[str, Array]:
        return {name: getattr(self, name) for name in ARRAYS}

    def plot(self) -> Figure:
        """|p_e,i|, the formation disagreement, f_i with its Proposition 15 floors and the
        attitude error angle of R~ over time, as a matplotlib Figure (a notebook shows it
        inline; ``.savefig(path)`` writes it)."""
        from .plot import displayable, run_figure

        return displayable(run_figure(self))

    def save(self, path: str | Path) -> Path:
        """Write an npz with every array, plus ``scenario`` and ``metrics`` as JSON strings.

        The file appears atomically: it is written to a temporary file next to ``path`` and
        renamed, so an interrupted save never leaves a half file.
        """
        path = Path(path)
        with files.atomic_write(path, what="npz") as fh:
            _savez_compressed(
                fh,
                scenario=np.array(self.scenario.to_json()),
                metrics=np.array(json.dumps(self.metrics.to_dict())),
                **self.arrays(),
            )
        return path


def _savez_compressed(fh: BinaryIO, **arrays: Array) -> None:
    """np.savez_compressed with the fastest deflate level (1): the same npz format, half the
    time for a few percent more bytes (it is most of the CLI's time after a run)."""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, value in arrays.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)


class Recorder:
    """Collects (state, evaluation) samples and turns them into a Result."""

    def __init__(self) -> None:
        self.rows: dict[str, list[Array]] = {name: [] for name in ARRAYS}

    def add(self, s: State, ev: Evaluation) -> None:
        c, ref, frame = ev.control, ev.reference, ev.frame
        values = {
            "t": np.float64(s.t),
            "position": s.position,
            "velocity": s.velocity,
            "attitude": s.attitude,
            "angular_velocity": s.angular_velocity,
            "attitude_error": c.attitude_error,
            "thrust": c.thrust,
            "torque": c.torque,
            "p_e": c.p_e,
            "v_e": c.v_e,
            "reference_position": ref.position,
            "reference_attitude": ref.attitude,
            "formation_position": frame.position[0],
            "formation_attitude": frame.rotation[0],
        }
        for name, value in values.items():
            self.rows[name].append(np.array(value, dtype=float))

    def __len__(self) -> int:
        return len(self.rows["t"])

    def arrays(self) -> dict[str, Array]:
        return {name: np.stack(rows) for name, rows in self.rows.items()}

    def recording(self, n: int) -> Recording:
        """The samples as a Recording (no samples: rows of zero length for ``n`` UAVs)."""
        if not len(self):
            return recording_arrays(0, n)
        return Recording(**self.arrays())

    def result(self, scenario: Scenario, stats: dict[str, float] | None = None) -> Result:
        """The Result of the recorded samples, with metrics computed over them."""
        return result_of(scenario, self.arrays(), stats)


def _check_finite(arrays: dict[str, Array]) -> None:
    """A last guard: an overflow the divergence checks did not see is a divergence too, never a
    result with NaN or infinity in it."""
    t = arrays["t"]
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            bad = ~np.isfinite(a).reshape(len(t), -1)
            row = int(np.argmax(bad.any(axis=1)))
            uav = -1
            if (
                a.ndim >= 2
                and a.shape[1] == arrays["position"].shape[1]
                and name
                not in (
                    "formation_position",
                    "formation_attitude",
                )
            ):
                uav = int(np.argmax(~np.isfinite(a[row]).reshape(a.shape[1], -1).all(axis=1)))
            raise DivergenceError(float(t[row]), uav, f"{name} is not finite (overflow)")


def result_of(
    scenario: Scenario,
    arrays: dict[str, Array],
    stats: dict[str, float] | None,
    certificate: Certificate | None = None,
) -> Result:
    """A Result from arrays named as ARRAYS, with metrics computed over them (the thrust
    floors from ``certificate``, made here if not given)."""
    _check_finite(arrays)
    cert = certify(scenario) if certificate is None else certificate
    m = metrics.compute(
        arrays["t"],
        arrays["p_e"],
        arrays["thrust"],
        cert.epsilon,
        scenario.metrics.formation_tolerance,
        scenario.metrics.tracking_tolerance,
    )
    return Result(scenario=scenario, metrics=m, stats=stats or {}, **arrays)
