"""Reading input files and writing output files without tracebacks or half files.

Input: ``read_json`` reads a bounded number of bytes, requires UTF-8 and refuses JSON that is
nested too deeply or holds integers too long to convert; every failure is an InputFileError
whose message names the file and the reason. Only a regular file is read (a symbolic link to
one included): a FIFO, a device or a socket is refused before it is opened, since reading one
can block for ever or never end.

Output: ``check_output`` refuses, before any work is done, a target that exists but is not a
regular file (a device such as /dev/null, a FIFO, a symlink, a directory) or that cannot be
written; ``atomic_write`` writes next to the target and renames, so a failure (a full disk, a
read-only folder, Ctrl-C) leaves the old file or nothing, never a partial one. Files get the
permissions a plain ``open()`` would give them under the user's umask (mkstemp's 0600 would
not).
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from .errors import InputFileError, OutputFileError

#: Largest input file read, bytes (a scenario of 20 000 UAVs is about 10 MB).
MAX_INPUT_BYTES = 64 * 1024 * 1024
#: Deepest JSON nesting accepted: scenario files are at most ~6 levels deep.
MAX_JSON_DEPTH = 64


def kind_of(mode: int) -> str:
    """What a file of st_mode ``mode`` is, for messages: 'a FIFO', 'a directory', ..."""
    return (
        "a regular file" if stat.S_ISREG(mode)
        else "a symbolic link" if stat.S_ISLNK(mode)
        else "a directory" if stat.S_ISDIR(mode)
        else "a FIFO" if stat.S_ISFIFO(mode)
        else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
        else "a socket" if stat.S_ISSOCK(mode)
        else "not a regular file"
    )  # fmt: skip


def _refuse_special(path: Path, mode: int) -> None:
    if stat.S_ISDIR(mode):
        raise InputFileError(f"{path}: is a directory, not a file")
    if not stat.S_ISREG(mode):
        raise InputFileError(
            f"{path}: is {kind_of(mode)}, not a regular file: refused without reading it "
            "(give the path of a file)"
        )


def open_input(path: str | Path) -> BinaryIO:
    """``path`` opened for reading in binary, if it is a regular file (InputFileError naming
    it otherwise). It is checked before it is opened, and opened without blocking, so that a
    FIFO put there meanwhile cannot hang the reader either (it is refused after the open)."""
    path = Path(path)
    try:
        _refuse_special(path, os.stat(path).st_mode)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except InputFileError:
        raise
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    try:
        _refuse_special(path, os.fstat(fd).st_mode)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def read_text(path: str | Path, limit: int = MAX_INPUT_BYTES) -> str:
    """The file's text (UTF-8), at most ``limit`` bytes."""
    path = Path(path)
    try:
        with open_input(path) as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    if len(data) > limit:
        raise InputFileError(f"{path}: larger than {limit / 2**20:.0f} MiB, refused")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(
            f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from exc


def _depth(text: str) -> int:
    """Deepest bracket nesting outside strings (a linear scan, no recursion)."""
    depth = best = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            best = max(best, depth)
        elif ch in "]}":
            depth -= 1
    return best


def parse_json(text: str, source: str) -> object:
    """JSON text as plain data. NaN and Infinity (which Python's json accepts) are parsed, so
    that validation refuses them naming the field ("Input should be a finite number")."""
    if _depth(text) > MAX_JSON_DEPTH:
        raise InputFileError(f"{source}: JSON nested deeper than {MAX_JSON_DEPTH} levels, refused")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(f"{source}: not valid JSON: {exc}") from exc
    except (ValueError, RecursionError) as exc:  # NaN, a 100 000-digit integer
        raise InputFileError(f"{source}: not valid JSON: {exc}") from exc


def read_json(path: str | Path, error: type[ValueError] = InputFileError) -> object:
    """The JSON of the file at ``path``; a failure is an ``error`` naming the file and the
    reason (a model's own error type: ScenarioError, GridError)."""
    try:
        return parse_json(read_text(path), str(path))
    except InputFileError as exc:
        if error is InputFileError:
            raise
        raise error(str(exc)) from exc


# ---- output ------------------------------------------------------------------------------------
def check_output(path: str | Path, what: str = "--out") -> Path:
    """Refuse a target that is not a regular file or cannot be written, before any work."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputFileError(f"{what}: {path}: {exc.strerror or exc}") from exc
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputFileError(
            f"{what}: {path} exists and is {kind_of(st.st_mode)}; only a regular file is "
            "replaced. Give a new file name."
        )
    if not parent.is_dir():
        raise OutputFileError(f"{what}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputFileError(f"{what}: folder {parent} is not writable")
    try:  # access() says yes to root on a read-only filesystem: try for real
        fd, probe = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputFileError(f"{what}: cannot write in {parent}: {exc.strerror or exc}") from exc
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_write(path: str | Path, what: str = "--out") -> Iterator[BinaryIO]:
    """Open a temporary file next to ``path``; on success it replaces ``path`` (mode 0666 less
    the umask), on any failure it is removed and an OSError becomes an OutputFileError."""
    path = check_output(path, what)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
        check_output(path, what)  # nothing special appeared there meanwhile
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OutputFileError(
                f"{what}: writing {path} failed: {exc.strerror or exc}; nothing was written"
            ) from exc
        raise


def write_bytes(path: str | Path, data: bytes, what: str = "--out") -> Path:
    with atomic_write(path, what) as fh:
        fh.write(data)
    return Path(path)
