"""Reading a Result npz (``Result.save``, ``run --out``) back, checked as untrusted input.

Every way a file can be wrong gives a ResultFileError naming the file and the reason: empty,
not a zip, truncated, pickled or object data, a missing array, a wrong shape, zero samples, a
UAV count that differs from its scenario, NaN or infinity, times that do not increase. Sizes are
checked from the zip directory and each array's header *before* anything is decompressed, so a
small file that inflates to gigabytes (a zip bomb) is refused without allocating it.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..errors import InputFileError, ScenarioError
from ..scenario.budget import MAX_OUTPUT_BYTES
from ..scenario.scenario import Scenario
from .result import ARRAYS

#: The largest result read back (uncompressed), bytes: the largest a run writes by default.
MAX_RESULT_BYTES = MAX_OUTPUT_BYTES
#: Per-sample shape of each array (n: the scenario's UAV count).
_TAIL = {
    "t": (),
    "position": ("n", 3),
    "velocity": ("n", 3),
    "attitude": ("n", 3, 3),
    "angular_velocity": ("n", 3),
    "attitude_error": ("n", 3, 3),
    "thrust": ("n",),
    "torque": ("n", 3),
    "p_e": ("n", 3),
    "v_e": ("n", 3),
    "reference_position": ("n", 3),
    "reference_attitude": ("n", 3, 3),
    "formation_position": (3,),
    "formation_attitude": (3, 3),
}
assert set(_TAIL) == set(ARRAYS)


class ResultFileError(InputFileError):
    """A result file that cannot be used; the message names the file and the reason."""


def _header(z: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> tuple[tuple, np.dtype]:
    """Shape and dtype from a .npy member's header (reads a few hundred bytes)."""
    with z.open(info) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        except (ValueError, OSError, EOFError, SyntaxError, zipfile.BadZipFile) as exc:
            raise ResultFileError(f"{where}: {info.filename} is not a valid .npy array") from exc
    return shape, dtype


def read_result(path: str | Path, max_bytes: int = MAX_RESULT_BYTES) -> tuple[Scenario, dict]:
    """The scenario and the arrays (named as simulation.ARRAYS) of a saved Result."""
    path = Path(path)
    where = str(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ResultFileError(f"{where}: cannot read: {exc.strerror or exc}") from exc
    if not path.is_file():
        raise ResultFileError(f"{where}: not a regular file")
    if size == 0:
        raise ResultFileError(f"{where}: the file is empty")
    if not zipfile.is_zipfile(path):
        raise ResultFileError(
            f"{where}: not an npz file (no zip directory: not a result, or truncated)"
        )
    try:
        with zipfile.ZipFile(path) as z:
            return _read(z, where, max_bytes)
    except (zipfile.BadZipFile, EOFError, OSError, zipfile.LargeZipFile) as exc:
        raise ResultFileError(f"{where}: corrupt or truncated npz file ({exc})") from exc


def _read(z: zipfile.ZipFile, where: str, max_bytes: int) -> tuple[Scenario, dict]:
    members = {info.filename.removesuffix(".npy"): info for info in z.infolist()}
    missing = [name for name in ("scenario", *ARRAYS) if name not in members]
    if missing:
        raise ResultFileError(
            f"{where}: not a formation-playground result: missing "
            + ", ".join(repr(m) for m in missing)
        )
    declared = sum(members[name].file_size for name in ("scenario", *ARRAYS))
    if declared > max_bytes:
        raise ResultFileError(
            f"{where}: would inflate to {declared / 2**30:.3g} GiB, above the limit of "
            f"{max_bytes / 2**30:.3g} GiB; refused"
        )
    headers = {name: _header(z, members[name], where) for name in ("scenario", *ARRAYS)}
    total = 0
    for name, (shape, dtype) in headers.items():
        if dtype.hasobject:
            raise ResultFileError(f"{where}: {name} holds pickled (object) data; refused")
        total += int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if total > max_bytes:
        raise ResultFileError(
            f"{where}: its arrays would need {total / 2**30:.3g} GiB, above the limit of "
            f"{max_bytes / 2**30:.3g} GiB; refused"
        )
    shape, dtype = headers["scenario"]
    if shape != () or dtype.kind != "U":
        raise ResultFileError(f"{where}: 'scenario' is not a JSON string")
    with z.open(members["scenario"]) as fh:
        text = str(np.lib.format.read_array(fh, allow_pickle=False))
    try:
        scenario = Scenario.from_json(text, source=f"{where}: scenario")
    except ScenarioError as exc:
        raise ResultFileError(str(exc)) from exc
    n = scenario.n
    t_shape = headers["t"][0]
    if len(t_shape) != 1:
        raise ResultFileError(f"{where}: 't' has shape {t_shape}, expected (samples,)")
    samples = t_shape[0]
    if samples == 0:
        raise ResultFileError(f"{where}: the run has no samples")
    for name in ARRAYS:
        shape, dtype = headers[name]
        expected = (samples, *(n if d == "n" else d for d in _TAIL[name]))
        if dtype.kind not in "fiu":
            raise ResultFileError(f"{where}: {name} has dtype {dtype}, expected numbers")
        if tuple(shape) != expected:
            if len(shape) >= 2 and "n" in _TAIL[name] and shape[0] == samples:
                if shape[1] != n:
                    raise ResultFileError(f"{where}: {name} has {shape[1]} UAVs, its scenario {n}")
            raise ResultFileError(f"{where}: {name} has shape {tuple(shape)}, expected {expected}")
    arrays = {}
    for name in ARRAYS:
        with z.open(members[name]) as fh:
            try:
                a = np.lib.format.read_array(fh, allow_pickle=False)
            except (ValueError, OSError, EOFError) as exc:
                raise ResultFileError(f"{where}: {name} is truncated or corrupt") from exc
        a = np.asarray(a, dtype=float)
        bad = ~np.isfinite(a)
        if bad.any():
            row = int(np.argmax(bad.reshape(samples, -1).any(axis=1)))
            raise ResultFileError(f"{where}: {name} contains NaN or infinity (sample {row})")
        arrays[name] = a
    t = arrays["t"]
    if samples > 1 and not (np.diff(t) > 0).all():
        k = int(np.argmax(~(np.diff(t) > 0)))
        raise ResultFileError(
            f"{where}: times do not increase (t[{k}] = {t[k]:g}, t[{k + 1}] = {t[k + 1]:g})"
        )
    return scenario, arrays
