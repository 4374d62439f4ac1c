"""Almost-global convergence (Proposition 15) from attitudes uniform on SO(3), upside down
included, with large position and velocity offsets, on a heterogeneous fleet."""

import numpy as np
import pytest

from formation_playground import certify, simulate
from formation_playground.maths.so3 import random_rotations
from support import rotation as exp
from support import scenario

N = 8


def fleet(seed):
    rng = np.random.default_rng(seed)
    attitudes = random_rotations(N, rng)
    # 177 degrees about x: practically upside down, not exactly on the unstable manifold
    attitudes[0] = exp(np.array([np.deg2rad(177.0), 0.0, 0.0]))
    uavs = []
    for i in range(N):
        m = float(rng.uniform(0.4, 2.5))
        d = rng.uniform(0.01, 0.05, 3) * m
        a = rng.standard_normal((3, 3)) * 0.002 * m
        inertia = np.diag(d) + 0.5 * (a + a.T)
        inertia = inertia + np.eye(3) * max(0.0, 1e-3 - np.linalg.eigvalsh(inertia).min())
        uavs.append(
            {
                "mass": m,
                "inertia": inertia.tolist(),
                "alpha": float(rng.uniform(0.3, 1.0)),
                "beta": float(rng.uniform(0.3, 1.0)),
                "shape": (
                    3.0 * np.array([np.cos(2 * np.pi * i / N), np.sin(2 * np.pi * i / N), 0])
                ).tolist(),
                "initial": {
                    "position": rng.uniform(-20, 20, 3).tolist(),
                    "velocity": rng.uniform(-4, 4, 3).tolist(),
                    "attitude": attitudes[i].tolist(),
                    "angular_velocity": rng.uniform(-4, 4, 3).tolist(),
                },
            }
        )
    return scenario(
        uavs=uavs,
        position_edges=[[i, (i + 1) % N] for i in range(N)],
        formation={"kind": "line", "velocity": [1.0, 0.5, 0.0]},
        controller={
            "sigma": {"kind": "bounded", "k0": 1.0, "kinf": 1.0},
            "K_omega": [0.2, 0.2, 0.2],
            "k": [1.0, 1.2, 1.4],
        },
        duration=60.0,
        output_dt=0.1,
        integrator={"method": "dop853", "rtol": 1e-7, "atol": 1e-9},
        metrics={"formation_tolerance": 0.05, "tracking_tolerance": 0.05},
    )


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_every_uav_converges_and_the_thrust_stays_above_epsilon(seed):
    s = fleet(seed)
    init = np.array([u.initial.attitude for u in s.uavs])
    assert np.any(init[:, 2, 2] < -0.99)  # one starts practically upside down
    cert = certify(s)
    assert cert.certified, cert.summary()
    r = simulate(s)
    assert r.metrics.tracking_time is not None, r.metrics.table()
    assert max(r.metrics.final_error) < 0.05
    angle = np.arccos(np.clip((np.trace(r.attitude_error[-1], axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert np.all(angle < 1e-2)
    assert np.all(r.thrust.min(axis=0) >= cert.epsilon)
    assert np.all(cert.epsilon > 0)
