"""Expectations (the ``expect`` section), the ``check`` command, ``run --json`` and
``testing.assert_meets``: what a pipeline or a user's test suite relies on."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import support
from formation_playground import Scenario, ScenarioError, load_preset, simulate
from formation_playground.commands.cli import main
from formation_playground.results.metrics import Metrics
from formation_playground.scenario.expect import Expectations, evaluate, from_metrics
from formation_playground.testing import assert_meets, failures

EXAMPLES = support.EXAMPLES


def metrics(**changes: object) -> Metrics:
    """Hand-made metrics of a 3-UAV run (the values are chosen here, not measured)."""
    base = dict(
        formation_time=4.0,
        tracking_time=9.0,
        max_error=[0.05, 0.30, 2.0],
        final_error=[0.001, 0.002, 0.003],
        min_thrust=[9.0, 8.0, 7.0],
        epsilon=[5.0, 8.5, 1.0],
        thrust_above_epsilon=[True, False, True],
        departure=[0.04, 0.3, 0.0],
        social=0.1133,
    )
    return Metrics(**{**base, **changes})


def scenario_with(expect: dict, preset: str = "paper-social", **changes: object) -> dict:
    data = load_preset(preset).model_dump(mode="json")
    return {**data, **changes, "expect": expect}


def write(tmp_path: Path, name: str, data: dict) -> str:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return str(path)


# ---- the models ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("expect", "message"),
    [
        ({"formation_time": {}}, "give at_least, at_most or both"),
        ({"social": {"at_least": 0.3, "at_most": 0.2}}, "is above at_most"),
        ({"formation_time": {"at_most": float("nan")}}, "finite"),
        ({"max_error": [{"uavs": [], "at_most": 1}]}, "at least 1 item"),
        ({"max_error": [{"uavs": [-1], "at_most": 1}]}, "greater than or equal to 0"),
        ({"diverges": True, "social": {"at_least": 0.1}}, "remove social"),
        ({"formation_tim": {"at_most": 1}}, "Extra inputs are not permitted"),
    ],
)
def test_bad_expectations_are_rejected_naming_the_field(expect, message):
    with pytest.raises(ScenarioError) as info:
        Scenario.from_data(scenario_with(expect))
    assert message in str(info.value)
    assert "expect" in str(info.value)


def test_a_uav_index_beyond_the_fleet_names_the_field():
    with pytest.raises(ScenarioError) as info:
        Scenario.from_data(scenario_with({"departure": [{"uavs": [0, 5], "at_most": 1}]}))
    assert "expect.departure[0].uavs: index 5 does not exist" in str(info.value)


def test_a_scenario_keeps_its_expectations_through_json():
    s = Scenario.from_data(scenario_with({"max_error": [{"uavs": [1], "at_least": 0.15}]}))
    again = Scenario.from_json(s.to_json())
    assert again.expect == s.expect
    assert again.expect.max_error[0].uavs == [1]


# ---- evaluate ------------------------------------------------------------------------------
def test_each_kind_of_bound_decides_by_the_values_it_names():
    expect = Expectations.model_validate(
        {
            "formation_time": {"at_most": 5},  # 4 s: pass
            "tracking_time": {"at_most": 8},  # 9 s: fail
            "social": {"at_least": 0.1, "at_most": 0.2},  # 0.1133: pass
            "max_error": [
                {"uavs": [0], "at_most": 0.1},  # 0.05: pass
                {"uavs": [0, 1], "at_least": 0.1},  # UAV 1 has 0.05: fail
            ],
            "min_thrust": [{"at_least": 7.5}],  # UAV 3 has 7.0: fail
            "thrust_above_epsilon": True,  # UAV 2: 8.0 < 8.5, fail
        }
    )
    checks = {c.name: c for c in evaluate(expect, metrics())}
    assert [c.passed for c in checks.values()] == [True, False, True, True, False, False, False]
    assert checks["max |p_e|, UAVs 1-2"].measured == "min 0.05 m (UAV 1)"
    assert checks["min f, every UAV"].measured == "min 7 N (UAV 3)"
    assert checks["f_i >= eps_i, every UAV"].measured == "min f - eps = -0.5 N (UAV 2)"
    assert checks["tracking time"].measured == "9.000 s"


def test_a_run_that_never_forms_fails_any_time_bound():
    expect = Expectations.model_validate({"formation_time": {"at_least": 0}})
    (check,) = evaluate(expect, metrics(formation_time=None))
    assert not check.passed and check.measured == "never"


def test_an_expected_divergence_that_does_not_come_fails():
    (check,) = evaluate(Expectations(diverges=True), metrics())
    assert not check.passed and check.expected == "diverges"


def test_expectations_from_a_run_hold_for_it_and_fail_for_a_different_one():
    social = simulate(load_preset("paper-social"))
    expect = from_metrics(social.metrics)
    assert all(c.passed for c in evaluate(expect, social.metrics))
    nonsocial = simulate(load_preset("paper-nonsocial"))
    failed = {c.name for c in evaluate(expect, nonsocial.metrics) if not c.passed}
    assert "social measure" in failed  # 0.02 m against 0.18 m


# ---- testing.assert_meets -------------------------------------------------------------------
def test_assert_meets_passes_the_paper_claims_and_lists_what_fails():
    result = simulate(load_preset("paper-social"))
    assert_meets(result, {"max_error": [{"uavs": [0, 1, 2, 3], "at_least": 0.15}]})
    with pytest.raises(AssertionError) as info:
        assert_meets(result, {"max_error": [{"uavs": [0, 1, 2, 3], "at_most": 0.1}]})
    assert "max |p_e|, UAVs 1-4: expected <= 0.1 m, measured max 0.37" in str(info.value)
    assert len(failures(result, {"social": {"at_least": 0.1}})) == 0


def test_assert_meets_without_expectations_uses_the_scenarios_own():
    scenario = Scenario.from_file(EXAMPLES / "paper-nonsocial.json")
    assert_meets(simulate(scenario))
    with pytest.raises(ValueError, match="has no expect section"):
        assert_meets(simulate(load_preset("paper-nonsocial").model_copy(update={"duration": 1})))


# ---- the check command ---------------------------------------------------------------------
def test_the_examples_are_the_presets_plus_their_claims():
    for example, preset in (
        ("paper-social", "paper-social"),
        ("paper-nonsocial", "paper-nonsocial"),
    ):
        data = json.loads((EXAMPLES / f"{example}.json").read_text())
        reference = load_preset(preset).model_dump(mode="json", exclude_none=True)
        for key in ("name", "description", "expect"):
            data.pop(key, None)
            reference.pop(key, None)
        assert data == reference, example


def test_check_runs_the_examples_and_they_pass(tmp_path, capsys):
    report = tmp_path / "report.json"
    junit = tmp_path / "report.xml"
    files = sorted(str(p) for p in EXAMPLES.glob("*.json"))
    assert len(files) >= 4
    code = main(["check", *files, "--json", str(report), "--junit", str(junit), "--quiet"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert f"{len(files)} file(s): {len(files)} passed" in out
    document = json.loads(report.read_text())
    assert document["schema"] == "formation-playground/check/1"
    assert document["passed"] is True
    by_name = {Path(f["file"]).name: f for f in document["files"]}
    assert by_name["far-start-linear.json"]["outcome"] == "passed"  # it diverged, as expected
    social = by_name["paper-social.json"]
    assert social["metrics"]["social"] > 0.15
    assert all(c["passed"] for c in social["checks"])
    suites = ET.parse(junit).getroot()
    assert len(suites) == len(files)
    assert all(s.get("failures") == "0" and s.get("errors") == "0" for s in suites)


def test_check_exit_codes_tell_failed_diverged_and_bad_input_apart(tmp_path, capsys):
    short = {"duration": 2.0}
    failing = write(tmp_path, "fails.json", scenario_with({"social": {"at_least": 5}}, **short))
    far = scenario_with({}, **short)
    far["controller"]["sigma"] = {"kind": "linear", "k0": 1.0}
    far["uavs"][4]["initial"]["position"] = [-20.0, -10.0, 1.0]
    diverging = write(tmp_path, "diverges.json", far)
    bad = write(tmp_path, "bad.json", scenario_with({"social": {"at_least": "x"}}))
    passing = write(tmp_path, "passes.json", scenario_with({}, **short))

    assert main(["check", passing, "--quiet"]) == 0
    assert main(["check", passing, failing, "--quiet", "--workers", "1"]) == 4
    assert main(["check", failing, diverging, "--quiet", "--workers", "1"]) == 3
    assert main(["check", diverging, bad, failing, "--quiet", "--workers", "1"]) == 2
    out = capsys.readouterr().out
    assert "fails.json" in out and "FAIL" in out
    assert "DIVERGED" in out and "UAV 5" in out
    assert "BAD INPUT" in out and "expect.social.at_least" in out


def test_check_json_to_stdout_is_pure_json_and_junit_counts_failures(tmp_path, capsys):
    failing = write(
        tmp_path,
        "fails.json",
        scenario_with({"social": {"at_least": 5}, "formation_time": {"at_most": 30}}, duration=2.0),
    )
    missing = str(tmp_path / "missing.json")
    junit = tmp_path / "junit.xml"
    code = main(["check", failing, missing, "--json", "-", "--junit", str(junit), "--quiet"])
    assert code == 2  # the missing file is bad input
    document = json.loads(capsys.readouterr().out)
    outcomes = [f["outcome"] for f in document["files"]]
    assert outcomes == ["failed", "bad input"]
    suites = {s.get("name"): s for s in ET.parse(junit).getroot()}
    assert suites[failing].get("failures") == "2"  # never formed within 2 s; social far below
    assert suites[missing].get("errors") == "1"


def test_check_in_local_processes_gives_the_same_reports(tmp_path, capsys):
    files = [str(EXAMPLES / "paper-social.json"), str(EXAMPLES / "far-start-linear.json")]
    reports = []
    for workers in ("1", "2"):
        assert main(["check", *files, "--workers", workers, "--json", "-", "--quiet"]) == 0
        document = json.loads(capsys.readouterr().out)
        reports.append(
            [(f["file"], f["outcome"], f["checks"], f["metrics"]) for f in document["files"]]
        )
    assert reports[0] == reports[1]


def test_check_on_a_dask_cluster_gives_the_same_reports(capsys):
    import distributed

    files = [str(EXAMPLES / "paper-nonsocial.json"), str(EXAMPLES / "far-start-linear.json")]
    assert main(["check", *files, "--workers", "1", "--json", "-", "--quiet"]) == 0
    local = json.loads(capsys.readouterr().out)["files"]
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        code = main(["check", *files, "--scheduler", cluster.scheduler_address, "--json", "-"])
    assert code == 0
    on_dask = json.loads(capsys.readouterr().out)["files"]
    strip = [(f["file"], f["outcome"], f["checks"], f["metrics"]) for f in local]
    assert strip == [(f["file"], f["outcome"], f["checks"], f["metrics"]) for f in on_dask]


def test_junit_of_a_passing_file_without_expect_is_one_passing_case(tmp_path, capsys):
    data = scenario_with({}, duration=1.0)
    del data["expect"]
    junit = tmp_path / "junit.xml"
    assert main(["check", write(tmp_path, "plain.json", data), "--quiet", "--junit",
                 str(junit)]) == 0  # fmt: skip
    (suite,) = ET.parse(junit).getroot()
    (case,) = suite
    assert case.get("name") == "load and run" and len(case) == 0  # no failure, no error
    assert "PASSED" in capsys.readouterr().out


def test_check_reports_are_well_formed_for_every_kind_of_file(tmp_path, capsys):
    """Every combination in one check: a file that passes with no expect section, one whose
    expectation fails, one that diverges unexpectedly, bad JSON, a missing file, and names
    with control characters (ESC, BEL, a newline) and a byte that is not UTF-8."""
    short = {"duration": 1.0}
    plain = scenario_with({}, **short)
    del plain["expect"]
    far = scenario_with({}, **short)
    far["controller"]["sigma"] = {"kind": "linear", "k0": 1.0}
    far["uavs"][4]["initial"]["position"] = [-20.0, -10.0, 1.0]
    names = [
        write(tmp_path, "no-expect.json", plain),
        write(
            tmp_path, "fails\x1b[31m\x07.json", scenario_with({"social": {"at_least": 5}}, **short)
        ),
        write(tmp_path, "diverges\nline.json", far),
        str(tmp_path / "missing\x1b]0;title\x07.json"),
        os.fsdecode(os.fsencode(tmp_path) + b"/latin-\xff.json"),  # byte 0xff: not UTF-8
    ]
    Path(names[-1]).write_text("{not json")
    junit, report = tmp_path / "junit.xml", tmp_path / "report.json"
    code = main(["check", *names, "--workers", "1", "--quiet", "--junit", str(junit),
                 "--json", str(report)])  # fmt: skip
    assert code == 2
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "\\x1b[31m" in out
    root = ET.fromstring(junit.read_bytes())  # well-formed XML, or this raises
    suites = list(root)
    assert len(suites) == len(names)
    by_outcome = [(s.get("tests"), s.get("failures"), s.get("errors")) for s in suites]
    assert by_outcome[0] == ("1", "0", "0")  # no expect: one passing case
    assert by_outcome[1][1] == "1" and by_outcome[2][1] == "1"  # failed; diverged
    assert by_outcome[3] == ("1", "0", "1") and by_outcome[4] == ("1", "0", "1")  # bad input
    assert [s.get("name") for s in suites][1:3] == [
        names[1].replace("\x1b", "\\x1b").replace("\x07", "\\x07"),
        names[2].replace("\n", "\\n"),
    ]
    assert suites[4].get("name").endswith("latin-\\xff.json")
    document = json.loads(report.read_text())
    assert [f["outcome"] for f in document["files"]] == [
        "passed", "failed", "diverged", "bad input", "bad input"
    ]  # fmt: skip
    assert document["files"][1]["file"] == names[1]  # JSON escapes the characters itself


def test_check_refuses_a_bad_report_target_before_running(tmp_path, capsys):
    code = main(["check", str(EXAMPLES / "paper-social.json"), "--json", str(tmp_path)])
    assert code == 2
    assert "--json" in capsys.readouterr().err


# ---- run --json ----------------------------------------------------------------------------
def test_run_json_to_stdout_has_the_summary_and_the_checks(capsys):
    code = main(["run", str(EXAMPLES / "paper-social.json"), "--quiet", "--json", "-"])
    captured = capsys.readouterr()
    assert code == 0
    document = json.loads(captured.out)  # nothing else on stdout
    assert document["schema"] == "formation-playground/run/1"
    assert document["n"] == 5 and document["samples"] == 3001
    api = simulate(Scenario.from_file(EXAMPLES / "paper-social.json")).metrics
    assert document["metrics"] == json.loads(json.dumps(api.to_dict()))  # the CLI is the API
    assert all(c["passed"] for c in document["checks"])
    assert "formation time" in captured.err  # the table went to stderr


def test_run_json_to_a_file_keeps_the_table_on_stdout(tmp_path, capsys):
    target = tmp_path / "summary.json"
    assert main(["run", "--preset", "paper-nonsocial", "--duration", "1", "--quiet",
                 "--json", str(target)]) == 0  # fmt: skip
    assert "formation time" in capsys.readouterr().out
    document = json.loads(target.read_text())
    assert document["scenario"] == "paper-nonsocial" and "checks" not in document
