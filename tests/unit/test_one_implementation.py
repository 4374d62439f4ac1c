"""The maths exists once; these tests check the two ways it runs and the parts it copies.

- The plain-Python execution (compiler.plain_python, used while numba compiles) and the compiled
  one agree to 1e-12 on every signal, option by option: they run the same operations.
- The compiled DOP853 takes the steps of scipy's DOP853 (driven by the same closed loop) and
  agrees with it to rounding error accumulated over the run; its tableau is scipy's.
- numba's cache is stamped with every module of compiled maths.
"""

from __future__ import annotations

import ast
import contextlib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import DOP853

from formation_playground import DivergenceError, Scenario, Simulation, load_preset, preset_names
from formation_playground.engine import execution, runs
from formation_playground.engine.state import State
from formation_playground.maths import dop853_tableau as ours
from formation_playground.maths.compiler import MODULES, PACKAGE
from formation_playground.maths.so3 import random_rotations
from formation_playground.scenario.scenario import reference_thrust_per_mass
from formation_playground.simulation import simulate

RTOL = 1e-12


def _uavs(n: int, rng: np.random.Generator, **extra: object) -> list[dict[str, object]]:
    return [{"shape": list(rng.uniform(-2, 2, 3)), **extra} for _ in range(n)]


def _options() -> dict[str, dict[str, object]]:
    """Scenarios covering every option of the reference and the controller."""
    rng = np.random.default_rng(7)
    inertia = [[0.03, 0.001, 0.0005], [0.001, 0.04, 0.0002], [0.0005, 0.0002, 0.06]]
    hetero = [
        {
            "mass": m,
            "inertia": inertia if i % 2 else [0.02 * m, 0.03 * m, 0.05 * m],
            "alpha": 0.2 + i,
            "beta": 1.5 - 0.3 * i,
            "shape": list(rng.uniform(-2, 2, 3)),
        }
        for i, m in enumerate([0.5, 1.2, 2.0, 0.8])
    ]
    hetero[1]["controller"] = {
        "K_omega": [[0.3, 0.01, 0.0], [0.01, 0.4, 0.02], [0.0, 0.02, 0.5]],
        "k": [0.4, 0.7, 1.3],
        "sigma_position": {"kind": "linear", "k0": 0.7},
        "sigma_velocity": {"kind": "bounded", "k0": 2.0, "kinf": 0.5},
    }
    loop = {
        "kind": "loop",
        "center": [0, 0, -11],
        "radius": 6.0,
        "angular_velocity": 1.8,
        "heading": {"kind": "pin", "body_axis": "y", "direction": [0, 1, 0]},
    }
    return {
        "line-breathing": {
            "uavs": _uavs(5, rng),
            "position_edges": [[0, 1], [1, 2], [2, 3], [3, 4], [4, 0]],
            "formation": {
                "kind": "line",
                "velocity": [1.0, -0.5, 0.2],
                "origin": [1, 2, -3],
                "breathing": {"amplitude": 0.3, "period": 4.0, "phase": 0.4},
            },
        },
        "circle-pin-x": {
            "uavs": _uavs(4, rng),
            "position_edges": [[0, 1], [1, 2], [2, 3]],
            "formation": {
                "kind": "circle",
                "radius": 4.0,
                "angular_velocity": -0.6,
                "phase": 0.3,
                "heading": {"kind": "pin", "body_axis": "x", "direction": [1, 0.2, 0]},
                "breathing": {"amplitude": 0.2, "period": 3.0},
            },
        },
        "loop-pin-y-breathing": {
            "uavs": _uavs(4, rng),
            "position_edges": [[0, 1], [1, 2], [1, 3]],
            "formation": {**loop, "breathing": {"amplitude": 0.1, "period": 5.0}},
        },
        "linear-sigma-different-graphs": {
            "uavs": _uavs(5, rng),
            "position_edges": [[0, 1], [1, 2], [2, 3], [3, 4]],
            "velocity_edges": [[0, 2], [0, 4], [1, 3]],
            "controller": {
                "sigma": {"kind": "linear", "k0": 0.8},
                "sigma_position_edge": {"kind": "bounded", "k0": 1.5, "kinf": 2.0},
                "sigma_velocity": {"kind": "bounded", "k0": 0.5, "kinf": 3.0},
            },
        },
        "heterogeneous-overrides": {
            "uavs": hetero,
            "position_edges": [[0, 1], [1, 2], [2, 3]],
            "velocity_edges": [],
            "formation": {"kind": "circle", "radius": 3.0, "angular_velocity": 0.4},
            "controller": {"K_omega": [0.2, 0.25, 0.3], "k": [0.5, 0.6, 0.7]},
        },
        "no-edges-tilt": {"uavs": _uavs(3, rng), "position_edges": []},
    }


def _scenario(name: str) -> Scenario:
    if name in preset_names():
        return load_preset(name)
    return Scenario.model_validate({"name": name, "duration": 10.0, **_options()[name]})


CASES = sorted(preset_names()) + sorted(_options())


def _perturbed(s: Scenario, t: float, seed: int) -> State:
    """The reference state at t moved off it: positions, velocities, attitudes, body rates."""
    rng = np.random.default_rng(seed)
    _, ref = runs.reference_at(s.model(), t)
    n = s.n
    return State(
        t,
        ref.position + rng.normal(0, 1.5, (n, 3)),
        ref.velocity + rng.normal(0, 1.0, (n, 3)),
        random_rotations(n, rng),
        ref.angular_velocity + rng.normal(0, 0.5, (n, 3)),
    )


def _assert_close(a: object, b: object, what: str, rtol: float = RTOL) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.abs(a).max(initial=0.0)))
    err = float(np.abs(a - b).max(initial=0.0))
    assert err <= rtol * scale, f"{what}: |plain - compiled| = {err:.3g} (scale {scale:.3g})"


@pytest.fixture
def plain():
    """Run the body on the plain-Python execution."""
    with contextlib.ExitStack() as stack:
        yield lambda: stack.enter_context(execution.compiled_in_this_thread(False))


@pytest.mark.parametrize("name", CASES)
def test_plain_and_compiled_agree_on_every_signal_and_step(name, plain):
    s = _scenario(name)
    model = s.model()
    state = _perturbed(s, 1.37, seed=len(name))
    compiled = runs.evaluate(model, state), runs.step(model, state, 0.01, 3)
    plain()
    slow = runs.evaluate(model, state), runs.step(model, state, 0.01, 3)
    for group in compiled[0]._fields:
        a, b = getattr(compiled[0], group), getattr(slow[0], group)
        for field in a._fields:
            _assert_close(getattr(a, field), getattr(b, field), f"{name} {group}.{field}")
    for field in ("position", "velocity", "attitude", "angular_velocity"):
        _assert_close(getattr(compiled[1], field), getattr(slow[1], field), f"{name} {field}")


@pytest.mark.parametrize("name", ["paper-social", "loop"])
def test_plain_and_compiled_runs_and_reference_checks_agree(name, plain):
    s = Scenario.model_validate({**_scenario(name).model_dump(), "duration": 0.3, "output_dt": 0.1})
    compiled = simulate(s), reference_thrust_per_mass(s)
    plain()
    slow = simulate(s), reference_thrust_per_mass(s)
    for field, value in compiled[0].arrays().items():
        _assert_close(value, slow[0].arrays()[field], field)
    assert compiled[0].stats["steps"] == slow[0].stats["steps"]
    assert compiled[0].stats["max_drift"] == pytest.approx(slow[0].stats["max_drift"], abs=1e-14)
    for a, b in zip(compiled[1], slow[1], strict=True):
        _assert_close(a, b, "reference extrema")


def test_divergence_is_reported_the_same_way_by_both(plain):
    s = Scenario.model_validate(
        {
            "name": "diverge",
            "uavs": [
                {"shape": [0, 0, 0], "initial": {"position": [0, 0, 60]}},
                {"shape": [1, 0, 0]},
            ],
            "position_edges": [[0, 1]],
            "controller": {"sigma": {"kind": "linear", "k0": 3.0}},
            "duration": 5.0,
        }
    )
    reports = []
    for run_plain in (False, True):
        if run_plain:
            plain()
        sim = Simulation(s, dt=0.01)
        with pytest.raises(DivergenceError) as info:
            sim.step(500)
        reports.append((str(info.value), sim.t))
    assert reports[0] == reports[1]


def _scipy_dop853(s: Scenario):
    """simulate() with dop853, by scipy's solver on the same closed loop: samples from its dense
    output, attitudes projected onto SO(3) by the SVD."""
    model = s.model()
    n = s.n
    state = s.initial_state(model)
    spec = s.integrator

    def split(t, y):
        p, v, r, w = np.split(y, [3 * n, 6 * n, 15 * n])
        return State(t, p.reshape(n, 3), v.reshape(n, 3), r.reshape(n, 3, 3), w.reshape(n, 3))

    def fun(t, y):
        st = split(t, y)
        rate = runs.evaluate(model, st).rate
        w = rate.body_rate
        hat = np.zeros((n, 3, 3))
        hat[:, 0, 1], hat[:, 0, 2], hat[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
        hat -= np.swapaxes(hat, 1, 2)
        d_att = st.attitude @ hat  # (5c)
        return np.concatenate([rate.velocity.ravel(), rate.acceleration.ravel(), d_att.ravel(),
                               rate.angular_acceleration.ravel()])  # fmt: skip

    y0 = np.concatenate([state.position.ravel(), state.velocity.ravel(),
                         state.attitude.ravel(), state.angular_velocity.ravel()])  # fmt: skip
    times = np.linspace(0.0, s.duration, round(s.duration / s.output_dt) + 1)
    solver = DOP853(fun, 0.0, y0, times[-1], rtol=spec.rtol, atol=spec.atol)
    samples, index, steps = [], 0, 0
    while index < len(times):
        interp = solver.dense_output() if solver.t_old is not None else None
        while index < len(times) and times[index] <= solver.t:
            y = solver.y if interp is None else interp(times[index])
            st = split(times[index], y)
            u, _, vt = np.linalg.svd(st.attitude)
            samples.append(st.replace(attitude=u @ vt))
            index += 1
        if index < len(times):
            solver.step()
            steps += 1
    return samples, steps


@pytest.mark.parametrize("name", ["paper-social", "loop", "heterogeneous-overrides"])
def test_dop853_takes_scipys_steps(name):
    s = Scenario.model_validate({**_scenario(name).model_dump(), "duration": 2.0,
                                 "integrator": {"method": "dop853"}})  # fmt: skip
    r = simulate(s)
    samples, steps = _scipy_dop853(s)
    assert r.stats["steps"] == steps
    assert len(samples) == len(r.t)
    for field in ("position", "velocity", "attitude", "angular_velocity"):
        theirs = np.array([getattr(x, field) for x in samples])
        err = np.abs(theirs - getattr(r, field)).max()
        assert err < 1e-9, f"{field}: {err:.3g}"


def test_dop853_tableau_is_scipys():
    from scipy.integrate._ivp import dop853_coefficients as scipy_tableau

    for name, theirs in [("A", "A"), ("B", "B"), ("C", "C"), ("ERROR3", "E3"), ("ERROR5", "E5"),
                         ("D", "D")]:  # fmt: skip
        assert np.array_equal(getattr(ours, name), getattr(scipy_tableau, theirs)), name


def test_every_module_with_compiled_maths_is_in_the_cache_stamp():
    """numba checks only a function's own file; compiler.MODULES stamps all of them, so every
    module that compiles must be listed (else editing it would leave stale callers cached)."""
    compiling = set()
    for path in Path(PACKAGE).glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "compiler":
                if any(a.name in ("jit", "inline", "inner") for a in node.names):
                    compiling.add(path.stem)
    assert compiling == set(MODULES)


def test_a_maths_function_is_stamped_with_every_module_of_maths():
    """numba stamps a cached function with its own file; the maths' cache adds the stamp of
    every module in compiler.MODULES, in the index numba's cache would write."""
    from numba.core import caching

    from formation_playground.maths import compiler, dop853

    numbas = caching.FunctionCache(dop853.rms.py_func)._cache_file
    ours = dop853.rms._cache._cache_file
    assert ours._source_stamp == (numbas._source_stamp, compiler._STAMP)
    assert ours._index_path == numbas._index_path == dop853.rms._cache.index_path


def test_a_function_without_a_python_entry_refuses_a_python_call():
    """compiler.inner builds no Python entry (numba would jump into nothing and crash the
    process): a Python call is refused and says the way round; py_func runs the same code."""
    from formation_playground.maths import compiler, rkmk4

    st, pos = rkmk4.stages(2), np.zeros((2, 3))
    vel, omg, att = pos.copy(), pos.copy(), np.broadcast_to(np.eye(3), (2, 3, 3)).copy()
    assert isinstance(rkmk4.combine, compiler.CPUDispatcher)  # numba still compiles its callers
    with pytest.raises(TypeError, match=r"rkmk4\.combine has no Python entry"):
        rkmk4.combine(0.01, pos, vel, att, omg, st)
    st.k_vel[:], st.k_acc[:], st.k_dom[:], st.d[:] = 1.0, 0.0, 0.0, 0.0
    rkmk4.combine.py_func(0.01, pos, vel, att, omg, st)
    assert np.array_equal(pos, np.full((2, 3), 0.01)) and np.array_equal(att[1], np.eye(3))


def _attributes_of(ir: str, symbol: str) -> set[str]:
    """The attributes of the function ``symbol`` defined in the LLVM IR ``ir``."""
    import re

    define = next(line for line in ir.splitlines() if line.startswith("define ") and symbol in line)
    groups = re.findall(r"#(\d+)", define.rsplit(")", 1)[1])
    words = set(define.rsplit(")", 1)[1].split())
    for group in groups:
        body = re.search(rf"^attributes #{group} = {{(.*)}}", ir, re.MULTILINE)
        assert body is not None
        words |= set(body.group(1).split())
    return words


def _ratio_elsewhere(x, scale):
    return x[0] / scale[0]


def test_the_maths_python_entries_are_not_optimised_but_the_maths_is():
    """The Python entry of a maths function (unpacking its arguments from Python objects) is
    translated without LLVM's optimisation; the function it calls is optimised as before, and
    numba functions from elsewhere keep numba's way."""
    import numba

    from formation_playground.maths import compiler, dop853

    ours = compiler._Dispatcher(
        py_func=dop853.rms.py_func, locals={}, targetoptions=dict(compiler._OPTIONS)
    )  # not cached: compiled here, so that its IR is at hand
    theirs = numba.njit(_ratio_elsewhere)  # a function of another module
    x, scale = np.array([3.0, 4.0]), np.array([1.0, 2.0])
    expected = np.sqrt(((3.0 / 1.0) ** 2 + (4.0 / 2.0) ** 2) / 2)
    assert ours(x, scale) == pytest.approx(expected, rel=1e-15)
    assert theirs(x, scale) == 3.0
    ours_version = next(iter(ours.overloads.values()))
    theirs_version = next(iter(theirs.overloads.values()))
    ir = ours_version.library.get_llvm_str()
    entry = _attributes_of(ir, ours_version.fndesc.llvm_cpython_wrapper_name)
    assert {"optnone", "noinline"} <= entry
    assert "optnone" not in _attributes_of(ir, ours_version.fndesc.mangled_name)
    theirs_ir = theirs_version.library.get_llvm_str()
    assert "optnone" not in _attributes_of(
        theirs_ir, theirs_version.fndesc.llvm_cpython_wrapper_name
    )


def _module_from(source):
    """A fresh module object executed from the file ``source`` (numba caches its functions
    by that file: a second one loads what the first compiled)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(source.stem, source)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_maths_counts_no_references(tmp_path):
    """The maths is compiled without numba's reference counting (every array comes from the
    Python caller); the same function compiled numba's way counts them."""
    source = tmp_path / "counting.py"
    source.write_text(
        "import numba\nfrom formation_playground.maths.compiler import jit\n"
        "def total(pair):\n    return pair[0].sum() + pair[1][1:].sum()\n"
        "ours = jit(total)\ntheirs = numba.njit(total)\n"
    )
    module = _module_from(source)
    pair = (np.ones(3), np.arange(4.0))
    assert module.ours(pair) == module.theirs(pair) == 9.0
    ours, theirs = (
        next(iter(d.overloads.values())).library.get_llvm_str()
        for d in (module.ours, module.theirs)
    )
    assert "NRT_incref" not in ours and "NRT_decref" not in ours
    assert "NRT_incref" in theirs and "NRT_decref" in theirs


def test_a_maths_function_returning_an_array_to_python_is_refused(tmp_path):
    """Without reference counting numba would return the whole array a view came from (here
    [0, 1, 2, 3] for x[1:]); the maths refuses to build such a Python entry."""
    source = tmp_path / "returning.py"
    source.write_text(
        "from formation_playground.maths.compiler import jit\n"
        "@jit\ndef tail(x):\n    return x[1:], 1.0\n"
        "@jit\ndef head(x):\n    return x[0], 1.0\n"
    )
    module = _module_from(source)
    assert module.head(np.arange(4.0)) == (0.0, 1.0)
    with pytest.raises(TypeError, match="tail returns an array to Python"):
        module.tail(np.arange(4.0))


def test_a_function_called_with_literals_is_compiled_once_unless_per_literal(tmp_path):
    """numba would compile a callee once per literal argument (row 0, row 1, ...); the maths'
    dispatchers compile one version per argument type, and per_literal keeps numba's way."""
    source = tmp_path / "literal_calls.py"
    source.write_text(
        "from formation_playground.maths.compiler import jit, per_literal\n"
        "@jit\ndef row(x, i):\n    return x[i]\n"
        "@per_literal\n@jit\ndef row_per_literal(x, i):\n    return x[i]\n"
        "@jit\ndef caller(x):\n"
        "    return row(x, 0) + 10 * row(x, 1) + 100 * row_per_literal(x, 0)"
        " + 1000 * row_per_literal(x, 1)\n"
    )
    module = _module_from(source)
    assert module.caller(np.array([1.0, 2.0])) == 1.0 + 20.0 + 100.0 + 2000.0
    assert [str(sig[1]) for sig in module.row.signatures] == ["int64"]
    assert sorted(str(sig[1]) for sig in module.row_per_literal.signatures) == [
        "Literal[int](0)", "Literal[int](1)"
    ]  # fmt: skip


def test_loading_only_loads_a_cached_version_and_refuses_to_compile(tmp_path):
    """A warm start loads from numba's cache and compiles nothing: under loading_only a
    version that is not cached raises NotCachedError (nothing compiled, nothing added), and once
    it is cached a fresh dispatcher loads it (a cache hit, no miss)."""
    import pytest

    from formation_playground.maths import compiler

    source = tmp_path / "cached_maths.py"
    source.write_text("from formation_playground.maths.compiler import jit\n\n\n"
                      "@jit\ndef thrice(x):\n    return 3.0 * x\n")  # fmt: skip
    thrice = _module_from(source).thrice
    assert not compiler.has_cache_index(thrice)
    with compiler.loading_only(), pytest.raises(compiler.NotCachedError, match="thrice"):
        thrice(1.5)
    assert thrice.signatures == [] and sum(thrice.stats.cache_misses.values()) == 0
    assert thrice(1.5) == 4.5  # outside: compiled, and saved into the cache
    assert compiler.has_cache_index(thrice)
    again = _module_from(source).thrice
    with compiler.loading_only():
        assert again(2.0) == 6.0
    assert sum(again.stats.cache_hits.values()) == 1
    assert sum(again.stats.cache_misses.values()) == 0


def test_numbas_cache_saves_and_loads_wait_for_the_index_lock(tmp_path):
    """A first start compiles in two processes into one cache; numba reads, extends and
    writes a function's index with no lock of its own, so the maths' cache index holds one
    around each save and load: here a save waits while another holder has the lock, then
    lands. The maths' dispatchers cache through that index."""
    import fcntl
    import threading
    import time

    from formation_playground.maths import compiler, dop853

    assert isinstance(dop853.rms._cache._cache_file, compiler._LockedIndex)
    cache = compiler._LockedIndex(str(tmp_path), "f-1.py311", "stamp")
    saved = threading.Event()
    with open(cache._index_path + ".lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # as the other process would hold it
        writer = threading.Thread(target=lambda: (cache.save("key", "data"), saved.set()))
        writer.start()
        time.sleep(0.3)
        assert not saved.is_set()
    writer.join(10)
    assert saved.is_set() and cache.load("key") == "data"


def test_a_wait_for_a_version_is_logged_where_the_environment_asks(tmp_path, monkeypatch):
    """With FORMATION_PLAYGROUND_WAIT_LOG set, a compile that waits for a version another
    holder has locked notes the wait, its length and the version; without it, nothing."""
    import fcntl
    import threading
    import time

    import numba

    from formation_playground.maths import compiler

    source = tmp_path / "waited_maths.py"
    source.write_text("from formation_playground.maths.compiler import jit\n\n\n"
                      "@jit\ndef twice(x):\n    return 2.0 * x\n")  # fmt: skip
    log = tmp_path / "waits.log"
    results = []
    for logged in (False, True):
        if logged:
            monkeypatch.setenv(compiler.WAIT_LOG, str(log))
        twice = _module_from(source).twice
        sig = (numba.int64,) if logged else (numba.float64,)  # a version not compiled yet
        with open(compiler.version_lock(twice, sig), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # as the other process would hold it
            compiling = threading.Thread(target=lambda t=twice, s=sig: results.append(t.compile(s)))
            compiling.start()
            time.sleep(0.3)
        compiling.join(30)
        assert not compiling.is_alive()
        assert log.exists() == logged
    (line,) = log.read_text().splitlines()
    assert "waited_maths.twice(int64,)" in line
    waited = float(line.split(" waited ")[1].split(" s ")[0])
    assert 0.25 <= waited < 30
    assert twice(3) == 6.0


def test_a_version_another_process_is_compiling_is_waited_for_then_loaded(tmp_path):
    """Two processes on an empty cache (a first start's two children, the test workers) share
    the compile: while one holds a version's compile lock, the other's compile of it waits,
    then loads the first one's code from the cache instead of compiling it again. Without the
    lock the other process compiles it itself (a cache miss)."""
    import fcntl
    import importlib
    import json
    import subprocess
    import sys
    import time

    import numba

    from formation_playground.maths import compiler

    (tmp_path / "shared_maths.py").write_text(
        "from formation_playground.maths.compiler import jit\n\n\n"
        "@jit\ndef twice(x):\n    return 2.0 * x\n"
    )
    sys.path.insert(0, str(tmp_path))
    try:
        twice = importlib.import_module("shared_maths").twice
    finally:
        sys.path.remove(str(tmp_path))
    sig = (numba.float64,)
    path = compiler.version_lock(twice, sig)
    assert path is not None
    other = subprocess.Popen(
        [sys.executable, "-c",
         "import json, sys; sys.path.insert(0, sys.argv[1]); import shared_maths as m;"
         " print('calling', flush=True); assert m.twice(1.5) == 3.0;"
         " print(json.dumps([sum(m.twice.stats.cache_hits.values()),"
         " sum(m.twice.stats.cache_misses.values())]))",
         str(tmp_path)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert other.stdout is not None
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # this process compiles the version, as the first would
        compiler._held.add(path)
        try:
            assert other.stdout.readline().strip() == "calling"
            time.sleep(1.0)  # the other is at the lock now (without it: compiling its own)
            twice.compile(sig)
        finally:
            compiler._held.discard(path)
    out, _ = other.communicate(timeout=120)
    assert other.returncode == 0
    assert json.loads(out) == [1, 0]  # one version loaded from the cache, none compiled


def test_where_no_lock_can_be_taken_numbas_cache_works_unlocked(tmp_path, monkeypatch):
    """A file system without locks (flock fails) runs the cache as numba alone would: a save
    lands and loads back, rather than the compile failing."""
    import errno

    from formation_playground.maths import compiler

    def no_locks(*_: object) -> None:
        raise OSError(errno.ENOLCK, "no locks here")

    monkeypatch.setattr(compiler.fcntl, "flock", no_locks)
    cache = compiler._LockedIndex(str(tmp_path), "f-1.py311", "stamp")
    cache.save("key", "data")
    assert cache.load("key") == "data"


SEPARATE_MATHS = (
    "from formation_playground.maths.compiler import jit, separate\n\n\n"
    "@separate\n@jit\ndef big(x):\n    return 2.0 * x\n\n\n"
    "@jit\ndef small(x):\n    return x + 1.0\n\n\n"
    "@jit\ndef caller(x):\n    return big(x) + small(x)\n"
)


def _declared_only(library, symbol: str) -> list[bool]:
    """For each function named ``symbol`` in ``library``'s machine-code module: a declaration?"""
    return [f.is_declaration for f in library._final_module.functions if f.name == symbol]


def test_a_separate_function_is_called_by_its_symbol_not_linked_into_its_callers(tmp_path):
    """numba links a copy of each compiled callee into its caller and translates it again;
    the caller of a separate function only declares it and calls its machine code, while an
    ordinary callee is still linked in (or inlined: then it is gone)."""
    source = tmp_path / "separate_maths.py"
    source.write_text(SEPARATE_MATHS)
    module = _module_from(source)
    assert module.caller(1.5) == 2.0 * 1.5 + 1.5 + 1.0
    caller = next(iter(module.caller.overloads.values())).library
    big, small = (next(iter(f.overloads.values())) for f in (module.big, module.small))
    assert _declared_only(caller, big.fndesc.mangled_name) == [True]
    assert _declared_only(big.library, big.fndesc.mangled_name) == [False]
    assert True not in _declared_only(caller, small.fndesc.mangled_name)


_LOAD_THE_CALLER = """
import json, sys
sys.path.insert(0, sys.argv[1])
import numba
from formation_playground.maths import compiler
if sys.argv[2] == "recompiled":  # the callee compiled anew, under another symbol
    import glob, os
    for path in glob.glob(os.path.join(sys.argv[1], "__pycache__", "separate_maths.big-*")):
        os.remove(path)
    for _ in range(3):  # numba numbers each function it compiles: move the count on
        numba.njit(lambda: 0)()
    import separate_maths as m
    m.big.compile((numba.float64,))
    try:
        with compiler.loading_only():
            m.caller(1.5)
        print("loaded", flush=True)
    except compiler.NotCachedError:
        print("not cached", flush=True)
import separate_maths as m
print(json.dumps([m.caller(1.5), sum(m.caller.stats.cache_hits.values()),
                  sum(m.caller.stats.cache_misses.values())]))
"""


def test_a_cached_caller_loads_its_separate_callee_first_or_is_compiled_again(tmp_path):
    """A caller of a separate function, loaded from numba's cache in a new process, calls a
    symbol that must be loaded before it (else the process crashes: a segmentation fault,
    checked without the hook): its reload hook loads the callee first. Where the callee was
    compiled anew under another symbol, the caller is not loaded (loading_only: NotCachedError)
    but compiled again, and it runs."""
    import json
    import subprocess
    import sys

    (tmp_path / "separate_maths.py").write_text(SEPARATE_MATHS)

    def run(mode: str) -> list[str]:
        done = subprocess.run([sys.executable, "-c", _LOAD_THE_CALLER, str(tmp_path), mode],
                              capture_output=True, text=True, timeout=120)  # fmt: skip
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout.split("\n")

    assert json.loads(run("first")[0]) == [5.5, 0, 1]  # compiled, and cached
    assert json.loads(run("cached")[0]) == [5.5, 1, 0]  # loaded, with its callee
    lines = run("recompiled")
    assert lines[0] == "not cached"
    assert json.loads(lines[1]) == [5.5, 0, 1]  # compiled again, not loaded
