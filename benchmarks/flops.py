"""Count the floating-point operations of one closed-loop evaluation per UAV.

Runs the maths' plain-Python execution (compiler.plain_python: the same functions, not
compiled) on arrays of counting floats: every +, -, *, / and sqrt on a UAV's data counts one
flop (x**k counts k - 1 products, a fractional power one). The count for 2N UAVs minus the count
for N, divided by N, is the cost per UAV including its share of the edges (ring graph: one
position edge and one velocity edge per UAV), without the per-evaluation work (frame motion)
that does not grow with n.

Usage: python benchmarks/flops.py  (benchmarks/run.py runs it)
"""

from __future__ import annotations

import math
import sys
import types

import numpy as np

COUNT = [0]


class C(float):
    """A float that counts the arithmetic done with it."""

    def _op(self, other: object, f) -> C:
        COUNT[0] += 1
        return C(f(float(self), float(other)))

    def __add__(self, o):
        return self._op(o, lambda a, b: a + b)

    def __radd__(self, o):
        return self._op(o, lambda a, b: b + a)

    def __sub__(self, o):
        return self._op(o, lambda a, b: a - b)

    def __rsub__(self, o):
        return self._op(o, lambda a, b: b - a)

    def __mul__(self, o):
        return self._op(o, lambda a, b: a * b)

    def __rmul__(self, o):
        return self._op(o, lambda a, b: b * a)

    def __truediv__(self, o):
        return self._op(o, lambda a, b: a / b)

    def __rtruediv__(self, o):
        return self._op(o, lambda a, b: b / a)

    def __neg__(self):
        return C(-float(self))

    def __pow__(self, k):
        COUNT[0] += max(1, int(k) - 1) if float(k).is_integer() else 1
        return C(float(self) ** float(k))


def _sqrt(x: float) -> C:
    COUNT[0] += 1
    return C(math.sqrt(float(x)))


def _obj(a: np.ndarray) -> np.ndarray:
    out = np.empty(np.shape(a), dtype=object)
    out.flat[:] = [C(x) for x in np.asarray(a, dtype=float).ravel()]
    return out


def _counting(x: object) -> object:
    """Float arrays (and floats) of a named tuple, recursively, as counting floats."""
    if isinstance(x, tuple) and hasattr(x, "_fields"):
        return type(x)(*(_counting(v) for v in x))
    if isinstance(x, np.ndarray) and x.dtype == float:
        return _obj(x)
    if isinstance(x, float):
        return C(x)
    return x


def per_uav_flops() -> float:
    import importlib

    from formation_playground import Scenario
    from formation_playground.maths import compiler
    from formation_playground.maths.model import evaluation

    # The plain execution runs each function in a copy of its module's globals, taken when it
    # is built: give every module of the maths a counting sqrt first (the maths allocates no
    # arrays, so every float it computes with comes from the counting arrays below).
    modules = [
        importlib.import_module(f"formation_playground.maths.{name}") for name in compiler.MODULES
    ]
    for module in modules:
        if hasattr(module, "math"):
            module.math = types.SimpleNamespace(
                sqrt=_sqrt, sin=math.sin, cos=math.cos, copysign=math.copysign
            )
    evaluate_into = compiler.plain_python(modules)["closed_loop.evaluate_into"]

    def count(n: int) -> int:
        ang = 2 * np.pi * np.arange(n) / n
        uavs = [{"shape": [3 * np.cos(a), 3 * np.sin(a), 0.0]} for a in ang]
        edges = [[i, (i + 1) % n] for i in range(n)]
        s = Scenario.model_validate({"name": "ring", "uavs": uavs, "position_edges": edges})
        model = s.model()
        st = s.initial_state(model)
        rng = np.random.default_rng(0)
        ev = _counting(evaluation(n))
        state = [_obj(st.position + rng.normal(size=(n, 3))), _obj(st.velocity), _obj(st.attitude),
                 _obj(st.angular_velocity)]  # fmt: skip
        COUNT[0] = 0
        evaluate_into(_counting(model), C(0.3), *state, ev)
        return COUNT[0]

    a, b = count(8), count(16)
    return (b - a) / 8


if __name__ == "__main__":
    print(per_uav_flops())
    sys.exit(0)
