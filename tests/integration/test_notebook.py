"""Notebooks: ``Result.plot()``, the inline 3D replay (``formation_playground.app.notebook.show``)
and the lesson notebook, run in a real Jupyter kernel (``jupyter nbconvert --execute``, on the
kernel the README registers) with no server of ours running."""

from __future__ import annotations

import html
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import support
from formation_playground import load_preset, simulate

LESSON = support.EXAMPLES / "lesson.ipynb"
README = support.REPO / "README.md"
NOTEBOOKS_PAGE = support.REPO / "docs" / "notebooks.md"


@pytest.fixture(scope="module")
def short_run():
    return simulate(load_preset("paper-social").model_copy(update={"duration": 4.0}))


def test_plot_draws_errors_thrust_and_attitude_angle_of_the_run(short_run):
    fig = short_run.plot()
    errors, disagreement, thrust, angle = fig.axes
    n = short_run.scenario.n
    expected = np.linalg.norm(short_run.p_e, axis=-1)  # (7a), computed here
    for i, line in enumerate(errors.get_lines()[:n]):
        assert np.allclose(line.get_ydata(), expected[:, i])
    pairs = short_run.p_e[:, :, None, :] - short_run.p_e[:, None, :, :]
    brute = np.linalg.norm(pairs, axis=-1).max(axis=(1, 2))  # max_ij |p_e,i - p_e,j|
    assert np.allclose(disagreement.get_lines()[0].get_ydata(), brute)
    assert np.allclose(thrust.get_lines()[0].get_ydata(), short_run.thrust[:, 0])
    # angle of R~ from the trace alone (small angles are within 1e-6 deg of it here)
    trace = np.trace(short_run.attitude_error, axis1=-2, axis2=-1)
    by_trace = np.degrees(np.arccos(np.clip((trace - 1) / 2, -1, 1)))
    for i, line in enumerate(angle.get_lines()[:n]):
        assert np.allclose(line.get_ydata(), by_trace[:, i], atol=1e-5)


def test_show_is_a_self_contained_page_in_an_iframe(short_run, tmp_path):
    from formation_playground.app.notebook import show

    replay = show(short_run, height=400)
    markup = replay._repr_html_()
    assert markup.startswith('<iframe srcdoc="') and "height: 400px" in markup
    page = html.unescape(markup.split('srcdoc="', 1)[1].split('" style=', 1)[0])
    assert page == replay.page and "<html" in page.lower()
    saved = replay.save(tmp_path / "replay.html")
    assert saved.read_text() == page


def test_the_committed_lesson_notebook_has_no_outputs():
    import nbformat

    notebook = nbformat.read(LESSON, as_version=4)
    code = [c for c in notebook.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)


def kernel_names(text: str) -> list[str]:
    """The kernel names that ``ipykernel install --name NAME`` lines of a page register."""
    return re.findall(r"ipykernel install [^\n]*--name ([\w.-]+)", text)


def test_the_readme_docs_and_notebook_name_one_kernel():
    import nbformat

    readme, page = kernel_names(README.read_text()), kernel_names(NOTEBOOKS_PAGE.read_text())
    assert len(readme) == 1 and page == readme
    spec = nbformat.read(LESSON, as_version=4).metadata.kernelspec
    assert spec.name == readme[0]


@pytest.mark.slow
def test_the_lesson_notebook_runs_as_the_readme_says_and_shows_its_figures(tmp_path):
    """The README's kernel registered (into a temporary prefix, not the user's Jupyter) and
    the notebook run by ``jupyter nbconvert --execute`` on the kernel its metadata names: a
    mismatch of the two names is a "No such kernel" here."""
    import nbformat

    (name,) = kernel_names(README.read_text())
    prefix = tmp_path / "prefix"
    install = [sys.executable, "-m", "ipykernel", "install", "--prefix", str(prefix)]
    subprocess.run([*install, "--name", name], check=True, capture_output=True)
    # Jupyter and IPython write their runtime and profile files here, not under $HOME.
    env = {
        **os.environ,
        "JUPYTER_PATH": str(prefix / "share" / "jupyter"),
        "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime"),
        "IPYTHONDIR": str(tmp_path / "ipython"),
    }
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "jupyter", "nbconvert", "--execute", "--to", "notebook",
         "--ExecutePreprocessor.timeout=600", "--output-dir", str(out), str(LESSON)],
        env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    notebook = nbformat.read(out / LESSON.name, as_version=4)
    assert notebook.metadata.kernelspec.name == name
    outputs = [o for c in notebook.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    kinds = [kind for o in outputs for kind in o.get("data", {})]
    assert kinds.count("image/png") >= 3  # the overlay, Result.plot, the trade-off curve
    replays = [o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert len(replays) == 1 and replays[0].startswith("<iframe srcdoc=")
    printed = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "social measure" in printed  # the metrics table
    assert "viser" not in printed  # no server banner leaks into the notebook
