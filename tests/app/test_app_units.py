"""Unit tests of the playground's pure parts: draft edits, panel text, signals, CLI glue."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from formation_playground import Scenario, certify, load_preset
from formation_playground.app.panels import guarantee
from formation_playground.app.scene import quadrotor
from formation_playground.app.server.security import exposure_warning
from formation_playground.app.session import edits
from formation_playground.app.session.history import PlotHistory, per_uav_series
from formation_playground.app.session.snapshot import (
    attitude_error_angle,
    formation_disagreement,
    formation_disagreements,
)
from formation_playground.app.session.validation import validate


@pytest.fixture(scope="module")
def social() -> dict:
    return load_preset("paper-social").model_dump(mode="json")


def test_removing_an_a_edge_keeps_graph_b(social: dict) -> None:
    d = edits.set_edge(social, "position", 1, 2, False)
    assert (1, 2) not in edits.position_edges(d)
    assert (1, 2) in edits.velocity_edges(d)
    assert (1, 2) in edits.position_edges(social)  # the input is untouched
    s = validate(d)
    assert not certify(s).position_graph_connected and certify(s).velocity_graph_connected


def test_topologies_and_resize_keep_the_kind(social: dict) -> None:
    d = edits.set_topology(social, "both", "ring")
    assert edits.detect_topology(edits.position_edges(d), 5) == "ring"
    bigger = edits.resize(d, 8)
    assert len(bigger["uavs"]) == 8
    assert edits.detect_topology(edits.position_edges(bigger), 8) == "ring"
    assert validate(bigger).n == 8
    smaller = edits.resize(edits.set_edge(social, "position", 0, 4, True), 3)
    assert all(max(e) < 3 for e in edits.position_edges(smaller))
    with pytest.raises(ValueError):
        edits.resize(social, 0)


def test_per_uav_and_global_gains(social: dict) -> None:
    d = edits.set_uav_field(social, 4, "alpha", 2.0)
    assert [u["alpha"] for u in d["uavs"]][4] == 2.0
    assert d["uavs"][0]["alpha"] == pytest.approx(1 / 3)
    d = edits.set_uav_field(d, None, "beta", 0.0)
    assert validate(d) and not certify(validate(d)).beta_sum_positive
    d = edits.set_sigma(social, "linear", 2.0, 99.0)
    assert validate(d).controller.sigma.kind == "linear"
    assert "linear sigma" in certify(validate(d)).summary()
    d = edits.set_k_omega(edits.set_k(social, (0.5, 1.0, 2.0)), 3.0)
    s = validate(d)
    assert s.controller.k == (0.5, 1.0, 2.0) and s.controller.K_omega == (3.0, 3.0, 3.0)


def test_equal_k_is_rejected_with_the_field_name(social: dict) -> None:
    # A gain is checked when it is set (the short path validates only what changed).
    with pytest.raises(ValueError, match=r"invalid gain\n  k: .*distinct"):
        edits.set_k(social, (1.0, 1.0, 2.0))


def test_guarantee_panel_matches_the_paper() -> None:
    nonsocial = guarantee.markdown(certify(load_preset("paper-nonsocial")))
    assert nonsocial.startswith("**Not certified**")
    assert "saturation bound fails for UAV 2, 3, 4" in nonsocial
    assert "Not certified ≠ unstable" in nonsocial
    social = guarantee.markdown(certify(load_preset("paper-social")))
    assert social.startswith("**Certified**")
    assert "two-hop" in social


def test_attitude_error_angle_and_disagreement() -> None:
    c, s = np.cos(0.3), np.sin(0.3)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    assert attitude_error_angle(np.stack([np.eye(3), rz])) == pytest.approx([0.0, 0.3])
    assert attitude_error_angle(np.diag([1.0, -1, -1])[None]) == pytest.approx([np.pi])
    p = np.array([[0, 0, 0], [3, 4, 0], [1, 1, 0.0]])
    assert formation_disagreement(p) == pytest.approx(5.0)
    assert formation_disagreement(p + 7.0) == pytest.approx(5.0)  # a common offset is formed
    big = np.random.default_rng(0).normal(size=(400, 3))
    d = big[:, None] - big[None]
    assert formation_disagreement(big) == pytest.approx(np.sqrt((d * d).sum(-1)).max())
    # per sample, small and large fleets: the same as each sample alone, by brute force
    rng = np.random.default_rng(1)
    for n in (1, 2, 5, 301):
        samples = rng.normal(size=(3, n, 3))
        brute = [np.sqrt(((q[:, None] - q[None]) ** 2).sum(-1)).max() for q in samples]
        assert formation_disagreements(samples) == pytest.approx(brute)


def test_plot_history_is_a_sliding_window() -> None:
    from formation_playground import Simulation

    sim = Simulation(load_preset("paper-social"), dt=0.02)
    h = PlotHistory(5, capacity=4)
    h.add(sim.step_sampled(4, 1))
    h.add(sim.step_sampled(2, 1))
    assert len(h.t) == 4 and np.all(np.diff(h.t) > 0)
    whole = PlotHistory(5, capacity=4)  # the same six samples at once: the newest four
    whole.add(Simulation(load_preset("paper-social"), dt=0.02).step_sampled(6, 1))
    for name in ("t", "disagreement", "tracking", "thrust", "attitude_angle"):
        np.testing.assert_allclose(getattr(whole, name), getattr(h, name), rtol=0, atol=1e-12)
    assert h.t[-1] == pytest.approx(sim.t)
    # the newest sample, from the public state and evaluation: |p_e,i|, f_i, angle(R~_i)
    c = sim.evaluation.control
    assert np.allclose(h.tracking[-1], np.sqrt((c.p_e**2).sum(axis=1)), rtol=0, atol=1e-12)
    assert np.allclose(h.thrust[-1], c.thrust, rtol=0, atol=1e-12)
    cos = (np.trace(c.attitude_error, axis1=1, axis2=2) - 1) / 2
    assert np.allclose(h.attitude_angle[-1], np.degrees(np.arccos(np.clip(cos, -1, 1))), atol=1e-9)
    names, cols = per_uav_series(h.thrust, 5)
    assert names[0] == "UAV 1" and len(cols) == 5
    names, cols = per_uav_series(np.ones((3, 50)), 50)
    assert names == ["max", "mean"]


def test_exposure_warning() -> None:
    assert exposure_warning("127.0.0.1") is None
    assert "secret token" in (exposure_warning("0.0.0.0") or "")
    assert "no authentication" in (exposure_warning("0.0.0.0", token=False) or "")


def test_taken_port_is_reported() -> None:
    from formation_playground.app.server.playground import Playground

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        pg = Playground(load_preset("paper-social"), port=taken)
        try:
            assert pg.port != taken and pg.port_moved
            assert any(f"port {taken} is taken" in m for m in pg.messages())
            assert any(f":{pg.port}" in m for m in pg.messages())
        finally:
            pg.close()


def test_shipped_mesh_is_the_generated_one() -> None:
    v, f = quadrotor.load()
    v2, f2 = quadrotor.build()
    assert v.shape == v2.shape and np.array_equal(f, f2)
    assert np.allclose(v, v2, atol=1e-4)
    assert f.max() < len(v)


def test_exported_json_is_a_scenario(social: dict) -> None:
    s = validate(edits.set_uav_field(social, None, "alpha", 2.0))
    assert Scenario.model_validate_json(s.to_json()) == s
