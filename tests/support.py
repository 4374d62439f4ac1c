"""Independent helpers for the tests (nothing here is used by the package)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import expm

from formation_playground import Scenario
from formation_playground.engine.runs import evaluate
from formation_playground.engine.state import State
from formation_playground.maths.model import Model

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "tests" / "data"  # scenario files the tests read
EXAMPLES = REPO / "examples"
ARTIFACTS = REPO / "artifacts"  # git-ignored: screenshots a person may look at


def scenario(**overrides: object) -> Scenario:
    """A small valid scenario: 3 UAVs on a chain, line formation, with ``overrides``."""
    base: dict[str, object] = {
        "name": "test",
        "uavs": [
            {"shape": [0.0, 0.0, 0.0]},
            {"shape": [1.0, 0.0, 0.0]},
            {"shape": [0.0, 1.0, 0.0]},
        ],
        "position_edges": [[0, 1], [1, 2]],
        "duration": 2.0,
        "output_dt": 0.05,
    }
    base.update(overrides)
    return Scenario.model_validate(base)


def with_changes(s: Scenario, **changes: object) -> Scenario:
    return Scenario.model_validate({**s.model_dump(), **changes})


def aligned(model: Model, state: State, twist: np.ndarray | None = None) -> State:
    """The state with attitude and body rate set so that R~ = twist (default I) and omega~ = 0.

    R~ = R_d^T R_r^T R  =>  R = R_r R_d R~, and omega~ = 0  =>  omega = R^T R_r omega_r + R~^T
    omega_d (19). R_d depends on p_e, v_e only; omega_d on u_bar, i.e. on R: so R is set first.
    """
    n = state.n
    twist = np.broadcast_to(np.eye(3) if twist is None else twist, (n, 3, 3))
    ev = evaluate(model, state)
    r = ev.reference.attitude @ ev.control.desired_rotation @ twist
    s = state.replace(attitude=r)
    ev = evaluate(model, s)
    ref, c = ev.reference, ev.control
    omega = np.einsum("nji,njk,nk->ni", r, ref.attitude, ref.angular_velocity) + np.einsum(
        "nji,nj->ni", twist, c.omega_d
    )
    return s.replace(angular_velocity=omega)


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) written out independently of the package's hat()."""
    x, y, z = a
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(m: np.ndarray) -> np.ndarray:
    """The inverse of skew on the skew-symmetric part of m (..., 3, 3), written out here."""
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def rotation(theta: np.ndarray) -> np.ndarray:
    """exp(S(theta)) by scipy's matrix exponential, for rows theta (..., 3)."""
    theta = np.asarray(theta, dtype=float)
    flat = theta.reshape(-1, 3)
    return np.array([expm(skew(t)) for t in flat]).reshape(*theta.shape[:-1], 3, 3)


def rows(f, *arrays: np.ndarray) -> np.ndarray:
    """Apply a function of 3-vector tuples row by row: f(a[i], b[i], ...) for every i."""
    return np.array([f(*(tuple(a[i]) for a in arrays)) for i in range(len(arrays[0]))])


# ---- the playground in tests -------------------------------------------------------------------
#: Debian's chromium and the flags that work on these machines (never a downloaded browser):
#: devtools/chromium.py, shared with the benchmarks and the screenshot script.
from chromium import CHROMIUM, CHROMIUM_ARGS  # noqa: E402

#: Waiting for the playground and opening a protocol tab on it: devtools/protocol_client.py,
#: shared with the benchmarks.
from protocol_client import fly_to as fly_to  # noqa: E402
from protocol_client import open_tab as open_tab  # noqa: E402
from protocol_client import wait_until as wait_until  # noqa: E402


@contextlib.contextmanager
def chromium(profile: Path, timeout: float, **options: Any) -> Iterator[tuple[Any, Any]]:
    """Debian's chromium, headless, on a fresh ``profile`` directory (Playwright's persistent
    context, never a downloaded browser): (context, its first page), ``timeout`` s per action."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(profile), executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS, **options
        )
        ctx.set_default_timeout(timeout * 1000)
        yield ctx, ctx.pages[0] if ctx.pages else ctx.new_page()


def require_chromium() -> None:
    """Skip a browser test where Debian's chromium is missing, with the reason; under CI
    (``CI`` set, as ``.ci/run`` runs) fail instead: there a missing browser is a broken set-up,
    and a skipped browser test would pass a playground nobody drove."""
    import os
    from pathlib import Path

    import pytest

    if Path(CHROMIUM).exists():
        return
    reason = f"{CHROMIUM} not found; install Debian's chromium (apt-get install chromium)"
    if os.environ.get("CI"):
        pytest.fail(f"{reason}: .ci/run installs it, so this CI set-up is broken")
    pytest.skip(reason)


def slider(page: object, label: str) -> object:
    """Viser sliders have no accessible name: label -> its `for` container -> role=slider."""
    container = page.locator("label", has_text=label).first.get_attribute("for")  # type: ignore[attr-defined]
    return page.locator(f'[id="{container}"] [role="slider"]').first  # type: ignore[attr-defined]


def alive(pid: int) -> bool:
    """Process ``pid`` runs (Linux's /proc: it exists and is not a zombie)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def processes_with(variable: str) -> list[int]:
    """The running processes whose environment holds ``variable`` (Linux's /proc; a process
    started with it passes it to its children)."""
    from pathlib import Path

    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:  # gone meanwhile, or not ours to read
            continue
        if any(v.startswith(variable.encode() + b"=") for v in environ) and alive(int(entry.name)):
            found.append(int(entry.name))
    return found


def press_keys(page: object, handle: object, key: str, times: int) -> None:
    """Focus ``handle`` and press ``key`` ``times`` times, as a person at the keyboard does.
    The page's keyboard sends to the focused element at once; a locator's ``press`` waits for
    animation frames before each key, and software WebGL draws a running scene at about 2
    frames/s here, so ten locator presses took 11 s."""
    handle.focus()  # type: ignore[attr-defined]
    for _ in range(times):
        page.keyboard.press(key)  # type: ignore[attr-defined]


def serve_cli(
    *args: str, until: tuple[str, ...], timeout: float = 90.0, env: dict[str, str] | None = None
) -> str:
    """Run ``formation-playground serve *args`` (``env``: variables added to this process's)
    until every string in ``until`` was printed (or it exits); its output."""
    cmd = [sys.executable, "-m", "formation_playground", "serve", *args]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
    )  # fmt: skip
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))  # type: ignore[union-attr]
    reader.start()
    end = time.monotonic() + timeout
    try:
        while time.monotonic() < end and proc.poll() is None:
            if all(u in "".join(lines) for u in until):
                break
            time.sleep(0.1)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        reader.join(timeout=10)
    return "".join(lines)


def ws_status(url: str, origin: str | None, **headers: str) -> int:
    """101 if a WebSocket upgrade to ``url`` (viser's subprotocol, the Origin header a browser
    would send) was accepted, else the HTTP status the server answered."""
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    try:
        with connect(url.replace("http://", "ws://"), subprotocols=[f"viser-v{viser.__version__}"],
                     origin=origin, additional_headers=headers or None,
                     open_timeout=10):  # type: ignore[arg-type]  # fmt: skip
            return 101
    except InvalidStatus as exc:
        return exc.response.status_code


def http_status(port: int, host: str | None, path: str = "/") -> int:
    """The status of a GET of ``path`` with that Host header (None: none)."""
    import http.client

    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        connection.putrequest("GET", path, skip_host=True)
        if host is not None:
            connection.putheader("Host", host)
        connection.endheaders()
        return connection.getresponse().status
    finally:
        connection.close()


def view_fractions(cam: Any, points: np.ndarray, aspect: float) -> np.ndarray:
    """Each point's place in a tab's view, by a pinhole of the pose the server gave its camera
    (position, look-at, up, vertical fov): columns u, v (in [-1, 1] inside the view) and
    depth along the view direction."""
    position, look_at = np.asarray(cam.position), np.asarray(cam.look_at)
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, np.asarray(cam.up_direction, dtype=float))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - position
    depth = rel @ forward
    half = np.tan(0.5 * cam.fov)
    u = (rel @ right) / depth / (half * aspect)
    v = (rel @ up) / depth / half
    return np.column_stack([u, v, depth])


class BehindAFront:
    """A front (app/front.py) and two worker Playgrounds behind it, in this process (as
    ``serve --workers 2`` runs them, but sharing one process)."""

    def __init__(self, token: str | None = None, scenario: Scenario | None = None) -> None:
        from formation_playground import load_preset
        from formation_playground.app.server.front import Front
        from formation_playground.app.server.playground import Behind, Playground

        self.front = Front("127.0.0.1", 0)
        self.token = token
        self.workers = [
            Playground(
                scenario or load_preset("paper-social"), behind=Behind(self.front.port, token)
            )
            for _ in range(2)
        ]
        for k, pg in enumerate(self.workers):
            self.front.add(f"worker{k + 1}", pg.server.get_port())

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.front.port}" + (
            f"/?token={self.token}" if self.token else ""
        )

    def close(self) -> None:
        self.front.close()
        for pg in self.workers:
            pg.close()


class RunAlone:
    """Tests that measure rates run alone while the others share the machine: under pytest
    -n N, a test marked ``alone`` holds an exclusive lock, every other test a shared one.

    Two files in ``folder`` (one per test run, shared by its worker processes): ``lock``
    (flock) and ``waiting-<worker>`` while a worker waits to run alone, and runs. A shared
    taker first waits while any such file is there, so the tests that come after cannot
    starve the one that waits: it runs as soon as the tests already running end.
    """

    def __init__(self, folder: Path, worker: str) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder, self.worker = folder, worker

    @contextlib.contextmanager
    def alone(self) -> Iterator[None]:
        waiting = self.folder / f"waiting-{self.worker}"
        waiting.touch()
        try:
            with self._locked(fcntl.LOCK_EX):
                yield
        finally:
            waiting.unlink(missing_ok=True)

    @contextlib.contextmanager
    def shared(self, poll: float = 0.05) -> Iterator[None]:
        while any(self.folder.glob("waiting-*")):
            time.sleep(poll)
        with self._locked(fcntl.LOCK_SH):
            yield

    @contextlib.contextmanager
    def _locked(self, kind: int) -> Iterator[None]:
        with open(self.folder / "lock", "a") as f:
            fcntl.flock(f, kind)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)


#: A lock a test's thread holds while local processes start (test_study_executors).
HELD = threading.Lock()


def takes_the_held_lock(_: object) -> bool:
    """A task: whether HELD can be taken here within 5 s (a forked copy of a held lock cannot)."""
    got = HELD.acquire(timeout=5.0)
    if got:
        HELD.release()
    return got
