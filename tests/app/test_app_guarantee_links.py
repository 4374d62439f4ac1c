"""The guarantee panel with links that are not ideal: never "Certified", each broken
hypothesis listed, the thrust floor that survives, the live connectivity line."""

from __future__ import annotations

from formation_playground import certify, load_preset
from formation_playground.app.panels.guarantee import communication_lines, markdown, verdict
from formation_playground.scenario.scenario import Scenario


def _with(communication: dict | None) -> Scenario:
    data = {**load_preset("paper-social").model_dump(), "duration": 2.0}
    data["integrator"] = {"method": "rk4"}
    data["communication"] = communication
    return Scenario.model_validate(data)


def test_ideal_links_are_certified_in_the_panel():
    cert = certify(_with({}))
    assert verdict(cert).startswith("**Certified**")
    assert "ideal links" in markdown(cert)


def test_sampled_lossy_links_are_never_certified_in_the_panel():
    cert = certify(_with({"rate": 20, "loss": {"kind": "bernoulli", "p": 0.2},
                          "range": {"radius": 4.0}}))  # fmt: skip
    assert verdict(cert).startswith("**Not certified**")
    assert "the links are not ideal" in verdict(cert)
    panel = markdown(cert)
    assert "Certified**:" not in panel
    assert "still guaranteed: f_i ≥ ε_i" in panel
    for reason in cert.communication:
        assert reason in panel
    assert any("disconnected now" in line for line in communication_lines(cert, True))
    assert any("connected now" in line for line in communication_lines(cert, False))
