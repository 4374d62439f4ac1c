"""Every performance figure, measured side by side in one run.

    .venv/bin/python benchmarks/run.py          # about 4 minutes
    .venv/bin/python benchmarks/run.py --quick  # fewer repeats and sizes

Times are the least CPU time of several repeats (other processes share the machine; the load
average is printed); the cold start is timed as a whole process, wall and CPU. The numba kernel
is compiled on first use and cached on disk (numba ``cache=True``); a warm-up run before timing
makes sure the cache is loaded, so JIT time is excluded, as the issue asks.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

from formation_playground import Scenario, Simulation, load_preset, simulate
from formation_playground.engine import execution
from formation_playground.maths.closed_loop import evaluate_into

ROOT = Path(__file__).resolve().parent.parent
DT_CANDIDATES = [0.02, 0.01, 0.005]  # the stepping API uses the largest with error < 1 mm
DT = 0.01  # replaced in main() by that choice
FLOPS_PER_CYCLE = 16  # AVX2 + FMA, two 256-bit FMA pipes: 2 x 4 doubles x 2 flops


@contextlib.contextmanager
def running_on(name: str):
    """Run the body on the compiled maths ("numba") or its plain-Python execution ("plain", what
    the playground runs while numba compiles on a first start)."""
    with execution.compiled_in_this_thread(name != "plain"):
        yield name


def best(f: Callable[[], object], repeats: int) -> float:
    """Least CPU time of ``repeats`` calls of f. Everything timed this way is single-threaded
    compute with no I/O, so on an idle core its CPU time is its wall time; the CPU clock keeps
    the figures meaningful on a machine other processes share."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        f()
        times.append(time.process_time() - t0)
    return min(times)


# ---- scenarios ----------------------------------------------------------------------------------
def swarm(n: int, graph: str = "ring", seed: int = 0) -> Scenario:
    """n UAVs on a circle of the formation frame (1.5 m apart), alpha = beta = 0.5, UAV 0 off
    its reference; ``ring`` graph, or ``random``: 2n random edges (mean degree 4)."""
    rng = np.random.default_rng(seed)
    radius = max(2.0, 1.5 * n / (2 * np.pi))
    ang = 2 * np.pi * np.arange(n) / n
    uavs = [
        {"shape": [radius * np.cos(a), radius * np.sin(a), 0.0], "alpha": 0.5, "beta": 0.5}
        for a in ang
    ]
    uavs[0]["initial"] = {"position": [radius + 1.0, 0.5, 1.0]}
    if graph == "ring":
        edges = [[i, (i + 1) % n] for i in range(n)] if n > 2 else [[0, 1]]
    else:
        i = rng.integers(0, n, 2 * n)
        j = (i + rng.integers(1, n, 2 * n)) % n
        edges = sorted({(int(min(a, b)), int(max(a, b))) for a, b in zip(i, j, strict=True)})
    return Scenario.model_validate(
        {"name": f"{graph}-{n}", "uavs": uavs, "position_edges": edges, "duration": 1e4}
    )


def with_integrator(s: Scenario, **spec: object) -> Scenario:
    return Scenario.model_validate({**s.model_dump(), "integrator": spec})


# ---- measurements -------------------------------------------------------------------------------
def machine() -> dict[str, str]:
    import numba
    import scipy

    info = {}
    try:
        text = Path("/proc/cpuinfo").read_text()
        model = next(line for line in text.splitlines() if line.startswith("model name"))
        mhz = next(line for line in text.splitlines() if line.startswith("cpu MHz"))
        info["cpu"] = model.split(":")[1].strip()
        info["mhz"] = mhz.split(":")[1].strip()
    except (OSError, StopIteration):
        info["cpu"], info["mhz"] = platform.processor(), "nan"
    info["cores"] = str(os.cpu_count())
    info["load"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    info["versions"] = (
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, numba {numba.__version__}"
    )
    return info


def stepping_rtf(n: int, name: str, repeats: int, graph: str = "ring") -> tuple[float, float]:
    """(real-time factor, seconds per UAV-step) of Simulation.step at dt = DT."""
    with running_on(name):
        sim = Simulation(swarm(n, graph), dt=DT)
        sim.step(1)
        # about 0.3 s per repeat: ~7 us per UAV-step compiled, ~0.8 ms plain
        per_step = 7e-6 * n + 5e-5 if name == "numba" else 8e-4 * n
        steps = max(3, min(3000, int(0.3 / per_step)))
        wall = best(lambda: sim.step(steps), repeats)
    return steps * DT / wall, wall / (steps * n)


def paced_cpu_fraction(n: int, repeats: int, frame_rate: float = 30.0) -> float:
    """CPU fraction of one core at real time when step() is called once per frame (as the
    playground does), so the per-call overhead counts: wall per call x frame rate."""
    with running_on("numba"):
        sim = Simulation(swarm(n), dt=DT)
        per_frame = max(1, round(1.0 / (frame_rate * DT)))
        sim.step(per_frame)
        calls = 300
        wall = best(lambda: [sim.step(per_frame) for _ in range(calls)], repeats) / calls
    return wall / (per_frame * DT)  # CPU seconds per simulated (= real) second


def closed_loop_eval(n: int, name: str, repeats: int) -> float:
    from formation_playground.engine.runs import evaluate

    s = swarm(n)
    model = s.model()
    st = s.initial_state(model)
    with running_on(name):
        evaluate(model, st)
        calls = 200 if name == "numba" else 20
        return best(lambda: [evaluate(model, st) for _ in range(calls)], repeats) / calls


def rk4_error(dts: list[float]) -> dict[float, float]:
    """Max position error over 30 s of paper-social with fixed-step RKMK4 at each dt against a
    tight DOP853 solution (rtol 1e-12), sampled every 0.1 s."""
    s = load_preset("paper-social")
    s = Scenario.model_validate({**s.model_dump(), "output_dt": 0.1})
    ref = simulate(with_integrator(s, method="dop853", rtol=1e-12, atol=1e-14))
    out = {}
    for dt in dts:
        r = simulate(with_integrator(s, method="rk4", dt=dt))
        out[dt] = float(np.abs(r.position - ref.position).max())
    return out


def work_precision(repeats: int, quick: bool) -> tuple[list[tuple[str, float, float]], float]:
    """(method, max position error against a tight reference, wall s) for paper-social 30 s."""
    s = load_preset("paper-social")
    with running_on("numba"):
        ref = simulate(with_integrator(s, method="dop853", rtol=1e-13, atol=1e-15))
        rows = []
        rtols = [1e-6, 1e-8, 1e-10] if quick else [1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11]
        for rtol in rtols:
            sc = with_integrator(s, method="dop853", rtol=rtol, atol=rtol * 1e-2)
            r = simulate(sc)
            wall = best(lambda sc=sc: simulate(sc), repeats)
            err = float(np.abs(r.position - ref.position).max())
            rows.append((f"numba dop853 rtol {rtol:.0e} atol {rtol * 1e-2:.0e}", err, wall))
        for dt in [0.01, 0.005] if quick else [0.01, 0.005, 0.0025]:
            sc = with_integrator(s, method="rk4", dt=dt)
            r = simulate(sc)
            wall = best(lambda sc=sc: simulate(sc), repeats)
            err = float(np.abs(r.position - ref.position).max())
            rows.append((f"numba rk4 dt {dt:g}", err, wall))
        preset = best(lambda: simulate(s), repeats)
    with running_on("plain"):
        t0 = time.perf_counter()
        r = simulate(s)
        wall = time.perf_counter() - t0
        err = float(np.abs(r.position - ref.position).max())
        rows.append(("plain Python dop853 rtol 1e-08 atol 1e-10 (preset)", err, wall))
    return rows, preset


def cold_start(repeats: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (user + sys) seconds of `formation-playground run --preset paper-social`."""
    exe = Path(sys.executable).with_name("formation-playground")
    cmd = [str(exe), "run", "--preset", "paper-social", "--quiet"]
    times, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.npz"
        subprocess.run([*cmd, "--out", str(out)], check=True, capture_output=True)  # warm cache
        for _ in range(repeats):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run([*cmd, "--out", str(out)], check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return times, cpu


@numba.njit  # not cached: numba would not see a change in evaluate_into (another file)
def _evaluations(model, pos, vel, att, omg, ev, count):
    for i in range(count):
        evaluate_into(model, 0.001 * i, pos, vel, att, omg, ev)


def evaluation_cost(n: int, repeats: int) -> float:
    """Seconds per UAV of one closed-loop evaluation, inside compiled code (ring graph)."""
    from formation_playground.maths.model import evaluation

    s = swarm(n)
    model = s.model()
    st = s.initial_state(model)
    args = (model, st.position, st.velocity, st.attitude, st.angular_velocity, evaluation(n))
    _evaluations(*args, 1)
    count = max(2, int(2e5 / n))
    return best(lambda: _evaluations(*args, count), repeats) / (count * n)


def flops_per_uav() -> float:
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "flops.py")],
        check=True,
        capture_output=True,
        text=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


# ---- report -------------------------------------------------------------------------------------
def verdict(ok: bool, detail: str = "") -> str:
    return ("met" if ok else "NOT MET") + (f" ({detail})" if detail else "")


def main() -> None:
    global DT
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and sizes")
    args = parser.parse_args()
    quick = args.quick
    rep = 2 if quick else 3
    m = machine()
    print("# formation-playground performance")
    print(f"machine: {m['cpu']}, {m['cores']} cores, {m['mhz']} MHz; {m['versions']}")
    print(f"load average at start: {m['load']} (other processes share the machine)")
    print(f"times: least CPU time of {rep} or more repeats; one thread\n")

    # warm up: load (or build) the numba cache
    t0 = time.perf_counter()
    with running_on("numba"):
        simulate(with_integrator(load_preset("paper-social"), method="rk4", dt=0.01))
        simulate(load_preset("paper-social"), duration=0.1)
        Simulation(swarm(5), dt=DT).step(2)
    print(f"warm-up (numba cache load or first compile): {time.perf_counter() - t0:.2f} s\n")

    print("## Closed-loop evaluation (runs.evaluate, n = 5, per call)")
    e_np, e_nb = closed_loop_eval(5, "plain", rep), closed_loop_eval(5, "numba", rep)
    print(f"plain {e_np * 1e6:8.1f} us   numba {e_nb * 1e6:8.1f} us   ratio {e_np / e_nb:5.1f}x")
    print("(both include allocating the Evaluation's arrays)\n")

    print("## 1. Choice of the fixed step: RKMK4 vs DOP853 rtol 1e-12, paper-social, 30 s")
    errs = rk4_error(DT_CANDIDATES)
    for dt, err in errs.items():
        print(f"dt = {dt:<6g} max position error {err * 1e3:12.3e} mm")
    DT = max(dt for dt, err in errs.items() if err < 1e-3)
    print(f"chosen dt = {DT} s (the largest candidate with error < 1 mm): "
          f"error {errs[DT] * 1e3:.3e} mm\n")  # fmt: skip

    print(f"## 1, 4. Stepping API (Simulation.step, ring graph, dt = {DT} s): real-time factor")
    sizes = [5, 50, 200, 1000, 5000]
    rtf: dict[int, float] = {}
    print(f"{'n':>6} {'numba RTF':>10} {'plain RTF':>10} {'speed-up':>9} {'us/UAV-step':>12}")
    for n in sizes:
        r_nb, c_nb = stepping_rtf(n, "numba", rep)
        rtf[n] = r_nb
        if n <= 200:
            r_np, _ = stepping_rtf(n, "plain", 1 if n >= 200 else rep)
            extra = f"{r_np:10.3f} {r_nb / r_np:8.0f}x"
        else:
            extra = f"{'-':>10} {'-':>9}"
        print(f"{n:>6} {r_nb:10.2f} {extra} {c_nb * 1e6:12.2f}")
    paced = paced_cpu_fraction(5, rep)
    print(f"n = 5: {100 / rtf[5]:.2f}% of one core at real time in long step() calls; "
          f"{100 * paced:.2f}% with one step() call per 30 Hz frame (per-call overhead "
          "included)\n")  # fmt: skip

    print("## 2. simulate(paper-social), 30 s: work-precision (error vs DOP853 rtol 1e-13)")
    rows, preset_wall = work_precision(rep + 2, quick)
    print(f"{'method':<48} {'max |rho - rho_ref|':>20} {'CPU time':>10}")
    for name, err, wall in rows:
        print(f"{name:<48} {err:20.2e} {wall * 1e3:8.1f} ms")
    numpy_wall = rows[-1][2]
    preset_err = next(e for nm, e, _ in rows if nm.startswith("numba dop853 rtol 1e-08"))
    print(f"preset (rtol 1e-8): {preset_wall * 1e3:.1f} ms, error {preset_err:.1e} m; "
          f"plain Python {numpy_wall:.2f} s: {numpy_wall / preset_wall:.0f}x\n")  # fmt: skip

    print("## 3. Cold start: `formation-playground run --preset paper-social --out run.npz`")
    cold, cold_cpu = cold_start(3 if quick else 5)
    print("wall per process: " + ", ".join(f"{t:.2f}" for t in cold)
          + f" s (best {min(cold):.2f}, median {statistics.median(cold):.2f})")  # fmt: skip
    print("CPU (user + sys) per process: " + ", ".join(f"{t:.2f}" for t in cold_cpu)
          + " s: the wall time on an idle core\n")  # fmt: skip

    print(f"## 5. Cost per UAV-step (numba, Simulation.step, dt = {DT} s)")
    scale_sizes = [10, 100, 1000, 10000]
    costs: dict[str, list[float]] = {}
    print(f"{'n':>6} {'ring us':>9} {'random us':>10}")
    for n in scale_sizes:
        row = []
        for graph in ("ring", "random"):
            _, c = stepping_rtf(n, "numba", rep, graph)
            costs.setdefault(graph, []).append(c)
            row.append(c)
        print(f"{n:>6} {row[0] * 1e6:9.2f} {row[1] * 1e6:10.2f}")
    spread = {g: max(c) / min(c) for g, c in costs.items()}
    print("max/min over n: " + ", ".join(f"{g} {s:.2f}" for g, s in spread.items()) + "\n")

    print("## 6. Flops per UAV per closed-loop evaluation (counted, ring graph)")
    flops = flops_per_uav()
    mhz = float(m["mhz"])
    peak = FLOPS_PER_CYCLE * mhz * 1e6
    print(f"{flops:.0f} flops (+ - * / sqrt each one) per UAV-evaluation; one core's peak "
          f"{peak / 1e9:.1f} GFLOP/s ({FLOPS_PER_CYCLE} flops/cycle at {mhz:.0f} MHz)")  # fmt: skip
    rate = 0.0
    for n in (1000, 10000):
        c = evaluation_cost(n, rep)
        rate = max(rate, flops / c)
        gflops = flops / c / 1e9
        share = flops / c / peak
        print(f"n = {n:>5}: {c * 1e9:6.0f} ns per UAV-evaluation = {gflops:.2f} GFLOP/s, "
              f"{share * 100:.1f}% of peak ({1 / share:.1f}x from it)")  # fmt: skip
    step_rate = flops * 4 / costs["ring"][-2]
    print(
        f"(within RKMK4 steps, n = 1000: {step_rate / 1e9:.2f} GFLOP/s counting only the "
        "closed loop)\n"
    )

    print("## Targets")
    t = [
        ("1  n = 1000 ring stepping >= 1.0x real time", f"{rtf[1000]:.2f}x", rtf[1000] >= 1.0,
         f"short by {1 / rtf[1000]:.2f}x" if rtf[1000] < 1 else ""),
        ("1  fixed dt error < 1 mm (paper-social, 30 s)", f"dt {DT}: {errs[DT] * 1e3:.1e} mm",
         errs[DT] < 1e-3, ""),
        ("1  n = 5 under 5% of a core at real time",
         f"{100 / rtf[5]:.2f}% ({100 * paced:.2f}% paced at 30 Hz)",
         max(100 / rtf[5], 100 * paced) < 5, ""),
        ("2  simulate(paper-social) <= 50 ms within 1e-6 m",
         f"preset {preset_wall * 1e3:.0f} ms (error {preset_err:.0e} m)",
         preset_wall <= 0.05 and preset_err < 1e-6, f"{preset_wall / 0.05:.2f}x the budget"),
        ("3  cold start <= 2 s", f"wall {min(cold):.2f} s best; CPU {min(cold_cpu):.2f} s",
         min(cold) <= 2.0, f"CPU {min(cold_cpu):.2f} s: the rest is waiting for a loaded machine"
         if min(cold_cpu) <= 2.0 else ""),
        ("4  stepping RTF at n = 200 (playground)", f"{rtf[200]:.1f}x", rtf[200] >= 1.0, ""),
        ("5  cost per UAV-step flat within 2x, n = 10..10000",
         ", ".join(f"{g} {s:.2f}x" for g, s in spread.items()), max(spread.values()) <= 2.0, ""),
        ("6  within 10x of one core's peak at large n", f"{peak / rate:.1f}x from peak",
         peak / rate <= 10, f"{peak / rate / 10:.1f}x short: scalar code, see docs"),
    ]  # fmt: skip
    for name, figure, ok, detail in t:
        print(f"{name:<52} {figure:<44} {verdict(ok, detail if not ok else '')}")


if __name__ == "__main__":
    main()
