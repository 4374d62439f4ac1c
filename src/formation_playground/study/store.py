"""The append-only results file that makes a batch resumable, and atomic table writes.

Each finished task is one JSON line ``{"key": ..., "scenario": ..., "row": {...}, "sha256":
...}``, flushed and fsynced before the next one is recorded, so an interrupted batch (Ctrl-C, a
killed job, a lost cluster) keeps every task that finished. ``scenario`` is the fingerprint of
what the row was computed from (:func:`fingerprint`), ``sha256`` the checksum of the key, the
fingerprint and the row.

The file is input like any other when a batch resumes, and may have been damaged or edited
since: a line is trusted only if it is UTF-8 JSON of that shape whose checksum matches and whose
row passes the batch's own check (``check_row``: types, ranges, no NaN). Any other line (cut
short by an interruption, edited, from an older version without a checksum, a second and
different row for one key) is moved to ``<file>.rejected`` (nothing is lost), one warning line
names the file and the lines, and its task runs again; its row is never copied into a table.
A file that cannot be read at all (a directory, a FIFO, no permission) is an InputFileError.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import sys
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from .. import files
from ..errors import InputFileError, OutputFileError, printable

Row = dict[str, Any]
#: The fields of a line, exactly.
LINE_FIELDS = frozenset({"key", "scenario", "row", "sha256"})
#: Reasons listed in the warning line at most (the rest are counted).
LISTED = 5


def _canonical(payload: object) -> bytes:
    return json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


def fingerprint(payload: object) -> str:
    """The SHA-256 (64 hex digits) of a JSON-serialisable description (key order ignored)."""
    return hashlib.sha256(_canonical(payload)).hexdigest()


def task_key(payload: object) -> str:
    """A stable 16-hex-digit key of a JSON-serialisable description of a task."""
    return fingerprint(payload)[:16]


def checksum(key: str, scenario: str, row: Row) -> str:
    """The checksum of one line's content."""
    return hashlib.sha256(_canonical([key, scenario, row])).hexdigest()


class _Line(NamedTuple):
    """A trusted line: its number in the file, its bytes and its content."""

    number: int
    raw: bytes
    key: str
    scenario: str
    row: Row


class ResultStore:
    """Rows of finished tasks by key, in an append-only JSON-lines file.

    ``check_row(row)`` raises ValueError (the reason) for a row that is not one of this batch's;
    ``warn`` gets the one line that reports untrusted lines (default: stderr)."""

    def __init__(
        self,
        path: str | Path,
        check_row: Callable[[Row], None] | None = None,
        warn: Callable[[str], None] | None = None,
    ) -> None:
        self.path = Path(path)
        self.rejected_path = self.path.with_name(self.path.name + ".rejected")
        self.check_row = check_row
        self.warn = warn or (lambda text: print(text, file=sys.stderr, flush=True))
        self.rows: dict[str, Row] = {}
        self.fingerprints: dict[str, str] = {}
        #: (line number, reason) of every line found untrusted, in file order
        self.rejected: list[tuple[int, str]] = []
        self._lines: dict[str, list[_Line]] = {}
        self._bad: list[tuple[int, bytes, str]] = []
        self._lines_read = 0  # lines in the file (appended ones counted on)
        if os.path.lexists(self.path):
            self._read()
            self.set_aside()

    # ---- reading ---------------------------------------------------------------------------
    def _read(self) -> None:
        if os.path.islink(self.path):
            raise InputFileError(
                f"{self.path}: is a symbolic link, not a results file; remove it or choose "
                "another --out folder"
            )
        try:
            fh = files.open_input(self.path)
        except InputFileError as exc:
            raise InputFileError(f"{exc}; the results file cannot be read") from exc
        try:
            with fh:
                for raw in fh:
                    self._lines_read += 1
                    self._take(self._lines_read, raw)
        except OSError as exc:
            raise InputFileError(
                f"{self.path}: cannot read: {exc.strerror or exc}; the results file cannot be read"
            ) from exc

    def _take(self, number: int, raw: bytes) -> None:
        try:
            key, scenario, row = self._parse(raw)
        except ValueError as exc:
            self._bad.append((number, raw, str(exc)))
            return
        line = _Line(number, raw, key, scenario, row)
        earlier = self._lines.get(key)
        if earlier is None:
            self._lines[key] = [line]
            self._use(line)
            return
        last = earlier[-1]
        if last.scenario != scenario or last.row.get("status") == "timeout":
            earlier.append(line)  # run again: a longer time limit, or another scenario
            self._use(line)
        elif _same(last.row, row):
            earlier.append(line)  # the same row twice: harmless
        else:
            clash = f"key {key} has another row at line"
            self._bad += [(old.number, old.raw, f"{clash} {number}") for old in earlier]
            self._bad.append((number, raw, f"{clash} {last.number}"))
            del self._lines[key]
            self.rows.pop(key, None)
            self.fingerprints.pop(key, None)

    def _use(self, line: _Line) -> None:
        self.rows[line.key] = line.row
        self.fingerprints[line.key] = line.scenario

    def _parse(self, raw: bytes) -> tuple[str, str, Row]:
        """(key, fingerprint, row) of a trusted line; ValueError (the reason) otherwise."""
        if not raw.endswith(b"\n"):
            raise ValueError("cut short (an interrupted write)")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"not UTF-8 (byte 0x{raw[exc.start]:02x})") from None
        try:
            entry = json.loads(text)
        except (ValueError, RecursionError):
            raise ValueError("not JSON") from None
        if not isinstance(entry, dict) or "key" not in entry or "row" not in entry:
            raise ValueError("not a results line")
        if "sha256" not in entry:
            raise ValueError("no checksum (written by an older version)")
        if set(entry) != LINE_FIELDS:
            raise ValueError(f"unexpected fields {sorted(set(entry) - LINE_FIELDS)}")
        key, scenario, row = entry["key"], entry["scenario"], entry["row"]
        if not (isinstance(key, str) and isinstance(scenario, str) and isinstance(row, dict)):
            raise ValueError("not a results line (key, scenario or row of the wrong type)")
        if entry["sha256"] != checksum(key, scenario, row):
            raise ValueError("its checksum does not match (edited or damaged)")
        if self.check_row is not None:
            try:
                self.check_row(row)
            except ValueError as exc:
                raise ValueError(f"bad row: {exc}") from None
        return key, scenario, row

    # ---- untrusted lines ---------------------------------------------------------------------
    def reject(self, key: str, reason: str) -> None:
        """Take the rows of ``key`` off the trusted ones (e.g. computed for another scenario
        than its task's): they go aside with the next :meth:`set_aside`."""
        for line in self._lines.pop(key, []):
            self._bad.append((line.number, line.raw, reason))
        self.rows.pop(key, None)
        self.fingerprints.pop(key, None)

    def set_aside(self) -> None:
        """Move the untrusted lines to ``<file>.rejected`` (appended, fsynced), rewrite the
        file with the trusted ones (atomically: the old file or the new, never half) and warn
        once, naming the file and the lines."""
        if not self._bad:
            return
        bad = sorted(self._bad)
        self._bad = []
        try:
            with open(self.rejected_path, "ab") as fh:
                for _, raw, _ in bad:
                    fh.write(raw if raw.endswith(b"\n") else raw + b"\n")
                fh.flush()
                os.fsync(fh.fileno())
            kept = sorted((line for lines in self._lines.values() for line in lines),
                          key=lambda line: line.number)  # fmt: skip
            write_atomic(self.path, b"".join(line.raw for line in kept))
        except OSError as exc:
            raise OutputFileError(
                f"{self.path}: cannot set untrusted lines aside: {exc.strerror or exc}"
            ) from exc
        self.rejected += [(number, reason) for number, _, reason in bad]
        listed = "; ".join(f"line {number}: {reason}" for number, _, reason in bad[:LISTED])
        more = f"; and {len(bad) - LISTED} more" if len(bad) > LISTED else ""
        self.warn(
            f"warning: {printable(self.path)}: {len(bad)} line(s) not trusted, moved to "
            f"{printable(self.rejected_path.name)}; their tasks run again ({printable(listed)}"
            f"{more})"
        )

    # ---- the rows ------------------------------------------------------------------------------
    def __contains__(self, key: str) -> bool:
        return key in self.rows

    def __len__(self) -> int:
        return len(self.rows)

    def append(self, key: str, row: Row, scenario: str = "") -> Row:
        """Record ``row`` of ``key`` (``scenario``: its fingerprint) and return it as it will
        read back (through JSON: a resumed batch sees the very same values)."""
        row = json.loads(json.dumps(row, allow_nan=True))
        entry = {"key": key, "scenario": scenario, "row": row,
                 "sha256": checksum(key, scenario, row)}  # fmt: skip
        raw = (json.dumps(entry, allow_nan=True) + "\n").encode()
        with self.path.open("ab") as fh:
            # Start on a fresh line if an interrupted write left the file without a newline.
            if fh.tell() > 0 and not self._ends_with_newline():
                fh.write(b"\n")
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        self._lines_read += 1
        line = _Line(self._lines_read, raw, key, scenario, row)
        self._lines.setdefault(key, []).append(line)
        self._use(line)
        return row

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"


def _same(a: Row, b: Row) -> bool:
    """The same result (the wall time, ``seconds``, aside)."""
    return {k: v for k, v in a.items() if k != "seconds"} == {
        k: v for k, v in b.items() if k != "seconds"
    }


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename: never a half file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def csv_text(rows: Iterable[Row], columns: Sequence[str]) -> str:
    """A CSV table of ``rows`` with ``columns``; None is written as an empty cell."""
    buf = io.StringIO()
    writer = csv.DictWriter(
        buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n"
    )
    writer.writeheader()
    for row in rows:
        writer.writerow({c: "" if row.get(c) is None else row.get(c) for c in columns})
    return buf.getvalue()


def savefig_atomic(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """``fig.savefig`` through a temporary file and a rename."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **kwargs)
    return write_atomic(path, buf.getvalue())
