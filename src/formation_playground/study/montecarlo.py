"""Monte Carlo over random initial conditions: evidence for "almost global" (Prop. 15).

Sample ``k`` of seed ``s`` is drawn from its own generator ``default_rng([s, k])``, so each
sample is the same whatever N, the order of completion or the machine it runs on: a run of
N = 10 000 contains the run of N = 100, and a worst case is regenerated from (seed, index).
Per sample, and for every UAV:

- the attitude R(0) is uniform (Haar) on SO(3): upside down included;
- the position and velocity are the reference's plus an offset uniform in a ball of the given
  radius; the body rate is uniform in a ball;
- the mass and the principal moments of inertia are uniform in the given ranges.

Each sample runs with the scenario's controller ("design", the saturated σ for the presets)
and, as the baseline, optionally with every σ linear with the same slope at zero ("linear").

Files in the output folder: ``samples.jsonl`` (the resumable results file), ``montecarlo.csv``
(one row per sample and variant), ``summary.json``, ``histograms.png`` and ``worst/*.json``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import ConfigDict, Field, ValidationError, model_validator

from ..engine.runs import reference_at
from ..errors import ScenarioError
from ..maths.so3 import random_rotations
from ..scenario.numbers import NumberFields
from ..scenario.scenario import MAX_INERTIA, MAX_MASS, MIN_INERTIA, MIN_MASS, Scenario
from . import variants
from .batch import BatchReport, Task, run_batch
from .executors import Executor
from .outcome import COLUMNS, DEFAULT_TIMEOUT, OutcomeRow, Seconds, check_with, simulate_row
from .store import ResultStore, Row, csv_text, fingerprint, write_atomic

RESULTS_FILE = "samples.jsonl"
TABLE_FILE = "montecarlo.csv"
SUMMARY_FILE = "summary.json"
WORST_DIR = "worst"
Variant = Literal["design", "linear"]
SAMPLE_COLUMNS = ("index", "variant", "max_initial_tilt_deg", "max_position_offset", "converged")
TABLE_COLUMNS = SAMPLE_COLUMNS + COLUMNS


class MonteCarloError(ValueError):
    """A Monte Carlo specification that cannot be run; the message names the field."""


Range = tuple[float, float]
#: Bounds of the drawn masses and principal moments: those of the scenario files.
_MASS = Field(ge=MIN_MASS, le=MAX_MASS)
_INERTIA = Field(ge=MIN_INERTIA, le=MAX_INERTIA)
MassRange = tuple[Annotated[float, _MASS], Annotated[float, _MASS]]
InertiaRange = tuple[Annotated[float, _INERTIA], Annotated[float, _INERTIA]]


class MonteCarloSpec(NumberFields):
    """How the random initial conditions are drawn."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    samples: int = Field(100, ge=1, le=10_000_000, description="N")
    seed: int = Field(
        0, ge=0, le=2**63, description="base seed; sample k uses default_rng([seed, k])"
    )
    position_radius: float = Field(5.0, ge=0, le=1e4, description="m, ball around the reference")
    velocity_radius: float = Field(2.0, ge=0, le=1e3, description="m/s, ball around the reference")
    angular_velocity_radius: float = Field(1.0, ge=0, le=1e3, description="rad/s, ball")
    uniform_attitude: bool = Field(True, description="R(0) uniform on SO(3); false: reference")
    mass: MassRange | None = Field(
        (0.5, 2.0), description="kg, uniform in [1e-3, 1e4]; null keeps the scenario's"
    )
    inertia: InertiaRange | None = Field(
        (0.5, 2.0), description="kg m^2, each principal moment uniform; null keeps the scenario's"
    )
    baseline: bool = Field(False, description="also run every sample with a linear σ")
    duration: float | None = Field(None, gt=0, le=1e5, description="override, s")
    output_dt: float | None = Field(None, ge=1e-6, le=1e5, description="override, s")

    @model_validator(mode="after")
    def _ranges(self) -> MonteCarloSpec:
        for name in ("mass", "inertia"):
            r = getattr(self, name)
            if r is not None and not 0 < r[0] <= r[1]:
                raise ValueError(f"{name}: need 0 < min <= max, got {list(r)}")
        return self

    @classmethod
    def parse(cls, data: object) -> MonteCarloSpec:
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            lines = ["invalid Monte Carlo specification"]
            for err in exc.errors():
                loc = ".".join(str(p) for p in err["loc"])
                lines.append(
                    f"  {loc or '(top level)'}: {err['msg'].removeprefix('Value error, ')}"
                )
            raise MonteCarloError("\n".join(lines)) from exc

    def variants(self) -> tuple[Variant, ...]:
        return ("design", "linear") if self.baseline else ("design",)

    def draw_key(self) -> dict[str, Any]:
        """What a sample depends on (not N, not the baseline flag): part of its task key."""
        return self.model_dump(mode="json", exclude={"samples", "baseline"})


def _ball(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    """n points uniform in the 3-D ball of ``radius``."""
    direction = rng.standard_normal((n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return direction * (radius * rng.random(n) ** (1 / 3))[:, None]


@dataclass(frozen=True)
class Draw:
    """The random part of one sample, per UAV (rows)."""

    attitude: np.ndarray  # (n, 3, 3), Haar-uniform on SO(3)
    position_offset: np.ndarray  # (n, 3), uniform in the ball
    velocity_offset: np.ndarray  # (n, 3)
    angular_velocity: np.ndarray  # (n, 3)
    mass: np.ndarray  # (n,)
    inertia: np.ndarray  # (n, 3) principal moments


def draw(spec: MonteCarloSpec, index: int, n: int) -> Draw:
    """The draws of sample ``index`` for ``n`` UAVs, from ``default_rng([seed, index])``.

    Everything is drawn, in a fixed order, whether used or not: a sample stays the same when
    one option (a radius, a range) changes.
    """
    rng = np.random.default_rng([spec.seed, index])
    return Draw(
        attitude=random_rotations(n, rng),
        position_offset=_ball(rng, n, spec.position_radius),
        velocity_offset=_ball(rng, n, spec.velocity_radius),
        angular_velocity=_ball(rng, n, spec.angular_velocity_radius),
        mass=rng.uniform(*(spec.mass or (1.0, 1.0)), size=n),
        inertia=rng.uniform(*(spec.inertia or (1.0, 1.0)), size=(n, 3)),
    )


def sample_scenario(base: Scenario, spec: MonteCarloSpec, index: int, variant: Variant) -> Scenario:
    """Sample ``index`` as a replayable scenario (the draws do not depend on ``variant``)."""
    d = draw(spec, index, base.n)
    ref = reference_at(base.model(), 0.0)[1]

    def edit(data: dict[str, Any]) -> None:
        for i, u in enumerate(data["uavs"]):
            attitude = d.attitude[i] if spec.uniform_attitude else ref.attitude[i]
            u["initial"] = {
                "position": (ref.position[i] + d.position_offset[i]).tolist(),
                "velocity": (ref.velocity[i] + d.velocity_offset[i]).tolist(),
                "attitude": attitude.tolist(),
                "angular_velocity": d.angular_velocity[i].tolist(),
            }
            if spec.mass is not None:
                u["mass"] = float(d.mass[i])
            if spec.inertia is not None:
                u["inertia"] = d.inertia[i].tolist()

    description = (
        f"Monte Carlo sample {index} of seed {spec.seed} from '{base.name}'"
        + (" with every σ linear (baseline)" if variant == "linear" else "")
        + f": attitudes {'uniform on SO(3)' if spec.uniform_attitude else 'on the reference'}, "
        f"position offsets within {spec.position_radius:g} m, velocity offsets within "
        f"{spec.velocity_radius:g} m/s. Replay: formation-playground run FILE.json"
    )

    def describe(data: dict[str, Any]) -> None:
        data["description"] = description

    edits = [edit, describe, variants.set_run(spec.duration, spec.output_dt)]
    if variant == "linear":
        edits.append(variants.set_sigma("linear"))
    name = f"{base.name}-mc-seed{spec.seed}-{index}" + ("-linear" if variant == "linear" else "")
    return variants.derive(base, *edits, name=name)


def sample_features(scenario: Scenario) -> Row:
    """How hard a sample is: the largest initial tilt from the reference and position offset."""
    model = scenario.model()
    ref = reference_at(model, 0.0)[1]
    x0 = scenario.initial_state(model)
    e3 = np.array([0.0, 0.0, 1.0])
    cos = np.einsum("nij,j,nik,k->n", x0.attitude, e3, ref.attitude, e3)
    tilt = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    offset = np.linalg.norm(x0.position - ref.position, axis=1)
    return {"max_initial_tilt_deg": float(tilt.max()), "max_position_offset": float(offset.max())}


def converged(row: Row) -> bool:
    """Ran to the end and tracked: max_i |p_e,i| settled below the scenario's tolerance."""
    return row["status"] == "ok" and row["tracking_time"] is not None


def montecarlo_sample(arg: tuple[str, str, int, Variant, float | None]) -> Row:
    """The task of one sample (top level, so that processes and Dask workers can run it)."""
    base_json, spec_json, index, variant, timeout = arg
    base = Scenario.model_validate_json(base_json)
    spec = MonteCarloSpec.model_validate_json(spec_json)
    try:
        scenario = sample_scenario(base, spec, index, variant)
    except ScenarioError as exc:  # this draw is not a valid scenario: recorded, the batch goes on
        row = dict.fromkeys(COLUMNS)
        row.update(status="failed", failure_reason=str(exc), index=index, variant=variant)
        row.update(dict.fromkeys(("max_initial_tilt_deg", "max_position_offset")))
        row["converged"] = False
        return row
    row = simulate_row(scenario, timeout)
    row.update(sample_features(scenario), index=index, variant=variant)
    row["converged"] = converged(row)
    return row


class SampleRow(OutcomeRow):
    """A Monte Carlo row as the results file must hold it: an outcome, the sample, its
    features and whether it converged."""

    index: Annotated[int, Field(ge=0)]
    variant: Variant
    max_initial_tilt_deg: Annotated[Seconds, Field(le=180)] | None  # degrees, in [0, 180]
    max_position_offset: Seconds | None  # m, non-negative and finite
    converged: bool

    @model_validator(mode="after")
    def _converged(self) -> SampleRow:
        if self.converged != converged(self.model_dump()):
            raise ValueError("converged does not follow from status and tracking_time")
        return self


def check_sample_row(row: Row) -> None:
    """ValueError (the reason) unless ``row`` is a Monte Carlo row (the results file's check)."""
    check_with(SampleRow, row)


@dataclass(frozen=True)
class MonteCarlo:
    rows: list[Row]  # by index, then variant
    summary: dict[str, Any]
    report: BatchReport
    worst: list[Path]


def plan(base: Scenario, spec: MonteCarloSpec, timeout: float | None) -> list[Task]:
    """The task of every sample and variant. Its fingerprint is that of what makes its
    scenario (the base scenario, the draw settings, the index, the variant), as its key is."""
    base_json, spec_json = base.model_dump_json(), spec.model_dump_json()
    base_dump, draw_key = base.model_dump(mode="json"), spec.draw_key()
    tasks = []
    for k in range(spec.samples):
        for v in spec.variants():
            made_of = fingerprint({"base": base_dump, "draw": draw_key, "index": k, "variant": v})
            tasks.append(Task(made_of[:16], (base_json, spec_json, k, v, timeout), made_of))
    return tasks


def run_montecarlo(
    base: Scenario,
    spec: MonteCarloSpec,
    out_dir: str | Path,
    executor: Executor,
    worst: int = 5,
    progress: bool = True,
    on_row: Callable[[str, Row], None] | None = None,
    timeout: float | None = DEFAULT_TIMEOUT,
) -> MonteCarlo:
    """Run every unfinished sample (and its baseline) on ``executor``; write the table, the
    summary, the worst cases and return them. ``timeout``: wall limit of one run, s."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # Validate the derived scenarios once here, so a bad combination fails before any task.
    sample_scenario(base, spec, 0, "design")
    tasks = plan(base, spec, timeout)
    store = ResultStore(out / RESULTS_FILE, check_sample_row)
    report = run_batch(
        tasks,
        montecarlo_sample,
        store,
        executor,
        "montecarlo",
        unit="runs",
        progress=progress,
        on_row=on_row,
        timeout=timeout,
    )
    rows = [report.rows[t.key] for t in tasks]
    write_atomic(out / TABLE_FILE, csv_text(rows, TABLE_COLUMNS))
    stats = summarise(rows, spec)
    write_atomic(out / SUMMARY_FILE, json.dumps(stats, indent=2, allow_nan=True) + "\n")
    paths = write_worst(base, spec, rows, out / WORST_DIR, worst)
    return MonteCarlo(rows=rows, summary=stats, report=report, worst=paths)


def _quantiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    v = np.asarray(values)
    return {
        "min": float(v.min()),
        "median": float(np.median(v)),
        "p90": float(np.quantile(v, 0.9)),
        "max": float(v.max()),
    }


def summarise(rows: list[Row], spec: MonteCarloSpec) -> dict[str, Any]:
    """Per variant: how many converged, how many lost thrust, and the distributions."""
    out: dict[str, Any] = {"seed": spec.seed, "samples": spec.samples, "variants": {}}
    for variant in spec.variants():
        rs = [r for r in rows if r["variant"] == variant]
        ok = [r for r in rs if r["status"] == "ok"]
        stalled = [r for r in rs if r["status"] == "timeout"]
        refused = [r for r in rs if r["status"] == "failed"]
        lost = [r for r in rs if r["thrust_positive"] is False]  # None: unknown (timed out)
        out["variants"][variant] = {
            "runs": len(rs),
            "converged": sum(1 for r in rs if r["converged"]),
            "converged_fraction": sum(1 for r in rs if r["converged"]) / len(rs),
            "diverged": len(rs) - len(ok) - len(stalled) - len(refused),
            "timeout": len(stalled),
            "failed": len(refused),
            "thrust_lost": len(lost),
            "settling_time": _quantiles([r["tracking_time"] for r in rs if r["converged"]]),
            "min_thrust": _quantiles([r["min_thrust"] for r in ok]),
            "min_epsilon": min(
                (r["min_epsilon"] for r in rs if r["min_epsilon"] is not None), default=None
            ),  # None: no sample was a valid scenario
            "certified": all(r["certified"] for r in rs),
        }
    return out


def summary_text(stats: dict[str, Any]) -> str:
    lines = [f"Monte Carlo: {stats['samples']} samples, seed {stats['seed']}"]
    for variant, s in stats["variants"].items():
        name = "design (as given)" if variant == "design" else "baseline: linear σ"
        lines.append(
            f"  {name}: converged {s['converged']}/{s['runs']} ({s['converged_fraction']:.1%}), "
            f"diverged {s['diverged']}, positive thrust lost in {s['thrust_lost']}"
            + (f", timed out {s['timeout']}" if s["timeout"] else "")
        )
        if s["settling_time"]:
            q = s["settling_time"]
            lines.append(
                f"    settling time median {q['median']:.2f} s, 90% {q['p90']:.2f} s, "
                f"max {q['max']:.2f} s"
            )
        if s["min_thrust"]:
            q = s["min_thrust"]
            eps = s["min_epsilon"]
            bound = f"certified floor ε {eps:.3g} N" if np.isfinite(eps) else "no certified floor"
            lines.append(
                f"    min thrust: lowest {q['min']:.3f} N, median {q['median']:.3f} N ({bound})"
            )
    return "\n".join(lines)


def worst_rows(rows: list[Row], count: int) -> list[Row]:
    """The hardest design samples: failures first, then the slowest to settle, then the lowest
    minimum thrust (where the saturation bound is tightest). Samples refused before running
    (``failed``) are not hard cases and are left out."""
    design = [r for r in rows if r["variant"] == "design" and r["status"] != "failed"]

    def badness(r: Row) -> tuple[float, float, float]:
        if r["status"] == "timeout":
            return (3.0, 0.0, 0.0)
        if r["status"] != "ok":
            return (2.0, -r["failure_time"], 0.0)
        if not r["converged"]:
            return (1.0, r["final_error"], 0.0)
        return (0.0, r["tracking_time"], -r["min_thrust"])

    ranked = sorted(design, key=badness, reverse=True)[:count]
    lowest = min(
        (r for r in design if r["status"] == "ok"), key=lambda r: r["min_thrust"], default=None
    )
    if lowest is not None and lowest not in ranked and count > 0:
        ranked.append(lowest)
    return ranked


def write_worst(
    base: Scenario, spec: MonteCarloSpec, rows: list[Row], folder: Path, count: int
) -> list[Path]:
    """Write the worst design samples (and, with the baseline, the first linear failures) as
    scenario JSON files that ``run`` and ``serve`` replay."""
    folder.mkdir(exist_ok=True)
    chosen = [(r, "design") for r in worst_rows(rows, count)]
    failures = [r for r in rows if r["variant"] == "linear" and r["status"] not in ("ok", "failed")]
    failures.sort(key=lambda r: r["status"] != "timeout")  # stalled runs first: the rarest
    chosen += [(r, "linear") for r in failures[:count]]
    paths = []
    for r, variant in chosen:
        scenario = sample_scenario(base, spec, r["index"], variant)
        tag = "linear-" + ("timeout" if r["status"] == "timeout" else "failure")
        tag = tag if variant == "linear" else "worst"
        path = folder / f"{tag}-seed{spec.seed}-{r['index']:05d}.json"
        paths.append(write_atomic(path, scenario.to_json() + "\n"))
    return paths
