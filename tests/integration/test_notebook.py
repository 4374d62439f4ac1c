"""Notebooks: ``Result.plot()``, the inline 3D replay (``formation_playground.app.notebook.show``)
and the lesson notebook, run in a real Jupyter kernel (nbclient) with no server of ours
running."""

from __future__ import annotations

import html

import numpy as np
import pytest

import support
from formation_playground import load_preset, simulate

LESSON = support.EXAMPLES / "lesson.ipynb"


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


@pytest.mark.slow
def test_the_lesson_notebook_runs_in_a_kernel_and_shows_its_figures():
    import nbformat
    from nbclient import NotebookClient

    notebook = nbformat.read(LESSON, as_version=4)
    NotebookClient(notebook, timeout=300, kernel_name="python3").execute()  # raises on error
    outputs = [o for c in notebook.cells if c.cell_type == "code" for o in c.outputs]
    kinds = [kind for o in outputs for kind in o.get("data", {})]
    assert kinds.count("image/png") >= 3  # the overlay, Result.plot, the trade-off curve
    replays = [o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert len(replays) == 1 and replays[0].startswith("<iframe srcdoc=")
    printed = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "social measure" in printed  # the metrics table
    assert "viser" not in printed  # no server banner leaks into the notebook
