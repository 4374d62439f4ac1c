"""The documentation is built and checked with the code: the site builds with ``--strict``, the
generated reference pages list every flag and every scenario field, every picture is made by a
script, the README's example runs and its commands are CI's, and no page reads like a diary."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
#: A changelog may carry dates and numbers: it is the one page that is history.
EXEMPT = {"CHANGELOG.md"}


def script(name: str) -> ModuleType:
    """A module of scripts/ (not a package: loaded from its file, its folder on sys.path)."""
    folder = str(ROOT / "scripts")
    if folder not in sys.path:
        sys.path.insert(0, folder)
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def pages() -> list[Path]:
    """The README and every hand-written page of the site."""
    found = [README, *sorted(DOCS.rglob("*.md"))]
    return [p for p in found if p.name not in EXEMPT]


# ---- the site -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path: Path) -> None:
    """``mkdocs build --strict`` into a temporary folder: a broken link or anchor, an API name
    mkdocstrings cannot find, a page left out of the nav, any warning fails the build."""
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "DISABLE_MKDOCS_2_WARNING": "true"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
         str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    log = done.stdout + done.stderr
    assert done.returncode == 0, log
    assert not re.findall(r"^WARNING\b.*$", log, re.M), log
    for page in ("index.html", "api/index.html", "reference/cli/index.html",
                 "reference/scenario-fields/index.html"):  # fmt: skip
        assert (site / page).is_file(), page
    api = (site / "api" / "index.html").read_text()
    for name in ("simulate", "Simulation", "Simulation.step_sampled", "Result", "Scenario",
                 "certify", "Certificate", "GainChange", "load_preset",
                 "testing.assert_meets"):  # fmt: skip
        assert f'id="formation_playground.{name}"' in api, name


def test_the_docs_extra_is_in_the_test_extra() -> None:
    """The README's test command installs ``.[test]``: it must bring what the build needs."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    assert set(extras["docs"]) <= set(extras["test"])


# ---- the generated reference pages --------------------------------------------------------------
def sections(page: str) -> dict[str, str]:
    """A page's second-level sections by their anchor (``## title {#anchor}``)."""
    parts = re.split(r"^## .*\{#([\w-]+)\}$", page, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def test_the_cli_reference_lists_every_flag_of_every_command() -> None:
    ref = script("docs_reference")
    by_command = sections(ref.cli_page())
    names = ref.cli_names()
    assert names and set(names) == set(by_command)
    for command, flags in names.items():
        for flag in flags:
            assert f"`{flag}`" in by_command[command], f"{command} {flag}"
    # every sub-command's every option string, as argparse knows them (not only the ones the
    # generator chose to list): the hidden --debug and --help are the only ones left out
    import argparse

    for command, sub in ref.subcommands(ref.build_parser()).items():
        for action in sub._actions:
            shown = action.help != argparse.SUPPRESS and not isinstance(
                action, argparse._HelpAction
            )
            for flag in action.option_strings if shown else ():
                assert f"`{flag}`" in by_command[command], f"{command} {flag}"


def test_the_scenario_reference_lists_every_field_of_every_model() -> None:
    """Walk the JSON schema (nested models included): every model has its section and every
    field of it a row."""
    from formation_playground import Scenario

    ref = script("docs_reference")
    by_model = sections(ref.scenario_page())
    schema = Scenario.model_json_schema()
    models = {"Scenario": schema, **schema["$defs"]}
    assert {ref.anchor(name) for name in models} == set(by_model)
    for name, model in models.items():
        for field in model["properties"]:
            assert re.search(rf"^\| `{field}` \|", by_model[ref.anchor(name)], re.M), (
                f"{name}.{field}"
            )


# ---- pictures -----------------------------------------------------------------------------------
IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+\.png)\)")


def test_every_picture_is_made_by_a_script() -> None:
    """Every picture a page shows exists and is made by scripts/docs_screenshots.py or
    scripts/docs_figures.py; every picture in docs/ is shown somewhere."""
    made = set(script("docs_screenshots").pictures()) | set(script("docs_figures").pictures())
    shown = set()
    for page in pages():
        for target in IMAGE.findall(page.read_text()):
            path = (page.parent / target).resolve()
            assert path.is_file(), f"{page.name}: {target}"
            assert path.parent == DOCS, f"{page.name}: {target} is not in docs/"
            shown.add(path.name)
    assert shown <= made, f"not made by a script: {sorted(shown - made)}"
    in_docs = {p.name for p in DOCS.glob("*.png")}
    assert in_docs <= shown, f"in docs/ but shown nowhere: {sorted(in_docs - shown)}"


def test_the_study_page_gives_the_commands_that_made_its_figures() -> None:
    figures = script("docs_figures").FIGURES
    text = " ".join((DOCS / "study.md").read_text().replace("\\\n", " ").split())
    for name, figure in figures.items():
        assert figure.shell("runs") in text, name


# ---- no diary -----------------------------------------------------------------------------------
MONTHS = (r"(?:Jan(?:uary)?|Feb(?:ruary)?|Mar(?:ch)?|Apr(?:il)?|May|June?|July?|Aug(?:ust)?|"
          r"Sep(?:t(?:ember)?)?|Oct(?:ober)?|Nov(?:ember)?|Dec(?:ember)?)")  # fmt: skip
DIARY = {
    "an issue number": re.compile(r"\b(?:issues?|PR|pull request)\s*#?\d+|(?<![\w&/])#\d+\b", re.I),
    "a commit hash": re.compile(r"\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b"),
    "a date": re.compile(
        rf"\b\d{{4}}-\d{{2}}-\d{{2}}\b|\b{MONTHS}\.?\s+(?:\d{{1,2}},?\s+)?\d{{4}}\b"
        rf"|\b\d{{1,2}}\s+{MONTHS}\.?\s+\d{{4}}\b"
    ),
}


def diary_entries(text: str) -> list[str]:
    found = []
    for what, pattern in DIARY.items():
        found += [f"{what}: {m.group(0)!r}" for m in pattern.finditer(text)]
    return found


def test_the_diary_patterns_find_what_they_should() -> None:
    for line in ("fixed in issue 13", "see #42", "before d309441", "on 2026-12-18",
                 "measured 18 December 2026", "in December 2026", "Dec. 3, 2026"):  # fmt: skip
        assert diary_entries(line), line
    for line in ("UAV 13", "1e-12", "30 frames/s", "[Uav](#model-uav)", "2 GiB", "May be",
                 "the 2 cores", "α = β = 1/3", "`#d62728`", "decade"):  # fmt: skip
        assert not diary_entries(line), line


@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_page_reads_like_a_diary(page: Path) -> None:
    """The docs describe the present: no issue numbers, commit hashes or dates."""
    assert not diary_entries(page.read_text())


def test_every_test_a_page_names_exists() -> None:
    """A page that says which test checks a promise (reliability.md's table) names tests that
    are there: a renamed or deleted test makes the page wrong."""
    named = {
        (page, path, test)
        for page in pages()
        for path, test in re.findall(r"(tests/[\w/]+\.py)::(test_\w+)", page.read_text())
    }
    assert len(named) > 30  # reliability.md alone names more
    missing = [
        f"{page.name}: {path}::{test}"
        for page, path, test in sorted(named)
        if not re.search(rf"^def {test}\(", (ROOT / path).read_text(), re.M)
    ]
    assert not missing, missing


# ---- the README ---------------------------------------------------------------------------------
def code_blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```$", text, re.M | re.S)


def ci_test_command() -> str:
    """The command .ci/run runs as "the README's test command, verbatim"."""
    lines = (ROOT / ".ci" / "run").read_text().splitlines()
    k = lines.index("# The README's test command, verbatim:")
    return lines[k + 1].strip()


SERVE = (
    "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/formation-playground serve"
)
FAST = '.venv/bin/python -m pytest -m "not slow and not browser" -n 2'


def test_the_readme_is_short_and_gives_the_two_commands() -> None:
    text = README.read_text()
    lines = text.splitlines()
    assert len(lines) <= 200, f"the README has {len(lines)} lines"
    commands = [block.strip() for block in code_blocks(text, "bash")]
    test_command = ci_test_command()
    assert test_command.startswith("python3 -m venv .venv && ")
    for command in (SERVE, test_command, FAST):
        assert command in commands, f"not in a code block of its own: {command}"
    # the two commands, the lesson and the headless example on the first screen
    first_screen = "\n".join(lines[:80])
    for what in (SERVE, test_command, "## The lesson", "```python"):
        assert what in first_screen, what


@pytest.mark.slow  # a few seconds: the first simulate and plot of a process
def test_the_readme_headless_example_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    (example,) = code_blocks(README.read_text(), "python")
    assert 10 <= len(example.splitlines()) <= 20
    monkeypatch.chdir(tmp_path)  # it writes its npz and png here, never into the tree
    exec(compile(example, "README.md", "exec"), {"__name__": "readme_example"})
    assert (tmp_path / "paper-social.npz").is_file()
    assert (tmp_path / "paper-social.png").is_file()
    assert "formation time" in capsys.readouterr().out
