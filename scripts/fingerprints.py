"""A fingerprint of every preset's runs, to show that a change leaves the results bit-identical.

    python scripts/fingerprints.py > before.txt    # on the old code
    python scripts/fingerprints.py > after.txt     # on the new code
    diff before.txt after.txt                      # no output: every array is bit-identical

Per preset it runs the headless ``simulate`` (the preset's own integrator and links) and the
stepping API as the playground steps it (``Simulation.step_sampled``, fixed-step RKMK4 at
dt = 0.02 s) with a mid-run gain change (``Simulation.set_gains``). Each line is the SHA-256 of
the raw bytes of every array, in a fixed order: one flipped bit anywhere changes it. Only the
public API is used, so the same script runs before and after a restructuring.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from formation_playground import GainChange, Simulation, load_preset, preset_names, simulate


def digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:24]


def stepped(name: str) -> dict[str, np.ndarray]:
    """What the playground does: 3 s of 0.02 s steps sampled every 0.04 s, then a gain change
    and 2 s more."""
    sim = Simulation(load_preset(name), dt=0.02)
    first = sim.step_sampled(150, every=2)
    sim.set_gains(GainChange(alpha=0.7, beta=1.3))
    second = sim.step_sampled(100, every=2, phase=150)
    out = {f"a.{k}": v for k, v in first._asdict().items()}
    out |= {f"b.{k}": v for k, v in second._asdict().items()}
    out["model.alpha"] = sim.model.alpha
    out["model.beta"] = sim.model.beta
    return out


def main() -> None:
    for name in preset_names():
        result = simulate(load_preset(name))
        metrics = hashlib.sha256(json.dumps(result.metrics.to_dict()).encode()).hexdigest()
        print(f"{name:<16} simulate {digest(result.arrays())}  metrics {metrics[:24]}")
        print(f"{name:<16} stepped  {digest(stepped(name))}")


if __name__ == "__main__":
    main()
