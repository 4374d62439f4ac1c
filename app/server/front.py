"""The front of a server with worker processes: one address for the tabs, byte for byte to a
worker, each new tab to the worker with the fewest.

A server process runs every tab's turns on one core: Python holds the GIL for most of a turn
(a frame's scene updates, the plot samples), so at 40 tabs one process is full at about 12–15
frames/s per tab while a second core idles (benchmarks/classroom_load.py). ``serve --workers
N`` runs N playground servers, each in its own process on a loopback port of its own, behind
this front on the address the tabs open.

The front reads a connection's request head (the first line and headers, at most
:data:`MAX_HEAD_BYTES`), then passes the connection through unchanged, in both directions,
to one worker:
- a WebSocket upgrade (a tab's session) to the worker with the fewest open WebSockets, so the
  tabs are spread evenly and every worker's frame rate falls alike;
- a page or asset request (each is a connection of its own: viser's HTTP server answers one
  request and closes) to the next worker in turn;
- the unlisted status page (``/_status``, ``/_status.json``) is asked of every worker with the
  tab's own request head, and their answers are joined into one.

The workers check everything as a server alone does (the token, the Origin, message sizes,
slow readers: security.py), against the front's address: the front trusts nothing and
decides nothing but the worker.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import itertools
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass

from .security import SEND_TIMEOUT, STATUS_PATH

#: A request head longer than this is refused (browsers send 1–2 kB).
MAX_HEAD_BYTES = 64 * 1024
#: A connection that sends no complete request head for this long is closed, s.
HEAD_TIMEOUT = 10.0
#: How long a worker may take to answer the status page, s.
STATUS_TIMEOUT = 5.0
#: Ports tried after the one asked for when it is taken (viser moves on the same way).
PORT_TRIES = 100
#: A side of a connection that reads nothing for this long is dropped, s: later than a
#: worker drops a tab that stops reading (security.SEND_TIMEOUT), which frees its session.
FRONT_SEND_TIMEOUT = SEND_TIMEOUT + 5.0
_CHUNK = 256 * 1024


@dataclass(frozen=True)
class RequestHead:
    """What the front reads of a request to choose a worker."""

    raw: bytes  # the head as received, passed on unchanged
    path: str  # the request target without the query
    upgrade: bool  # a WebSocket upgrade


def parse_head(raw: bytes) -> RequestHead | None:
    """The request head ``raw`` (up to and including the blank line), or None if it is not
    an HTTP/1.x request."""
    lines = raw.split(b"\r\n")
    parts = lines[0].split(b" ")
    if len(parts) != 3 or not parts[2].startswith(b"HTTP/1."):
        return None
    target = parts[1].decode("latin-1")
    upgrade = False
    for line in lines[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"upgrade" and value.strip().lower() == b"websocket":
            upgrade = True
    return RequestHead(raw, target.split("?", 1)[0], upgrade)


def with_connection_close(raw: bytes) -> bytes:
    """The head ``raw`` asking the server to close after its answer (the front reads it to
    the end)."""
    lines = [line for line in raw.split(b"\r\n") if not line.lower().startswith(b"connection:")]
    # lines ends with two empty strings (the blank line): insert before them.
    return b"\r\n".join([*lines[:-2], b"Connection: close", b"", b""])


@dataclass
class Worker:
    """One worker server, as the front sees it."""

    name: str
    host: str
    port: int
    tabs: int = 0  # open WebSockets routed to it
    routed: int = 0  # connections routed to it since the start


class Front:
    """Listens on ``host:port`` (0: any free port) in a thread of its own; :meth:`add` the
    workers as they come up, :meth:`remove` one that stopped."""

    def __init__(self, host: str, port: int, send_timeout: float = FRONT_SEND_TIMEOUT) -> None:
        self.host, self.requested_port = host, port
        self.send_timeout = send_timeout
        self.dropped = 0  # connections dropped because a side read nothing
        self.workers: list[Worker] = []
        self._lock = threading.Lock()
        self._turn = itertools.count()
        self._loop = asyncio.new_event_loop()
        self._server: asyncio.Server | None = None
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True, name="front")
        self._thread.start()
        try:
            self._server = self._run(self._listen())
        except BaseException:
            self._stop_loop()
            raise
        self.port: int = self._server.sockets[0].getsockname()[1]

    # ---- any thread ---------------------------------------------------------------------------
    def add(self, name: str, port: int, host: str = "127.0.0.1") -> Worker:
        worker = Worker(name, host, port)
        with self._lock:
            self.workers.append(worker)
        return worker

    def remove(self, name: str) -> None:
        """No new connections go to ``name`` (its open ones end as it stops)."""
        with self._lock:
            self.workers = [w for w in self.workers if w.name != name]

    def tabs(self) -> dict[str, int]:
        """Open WebSockets per worker."""
        with self._lock:
            return {w.name: w.tabs for w in self.workers}

    def close(self) -> None:
        """Stop listening and end every connection passed on (a second call does nothing)."""
        if self._loop.is_closed():
            return
        with contextlib.suppress(Exception):
            self._run(self._shutdown(), timeout=5.0)
        self._stop_loop()

    # ---- the loop -----------------------------------------------------------------------------
    def _run(self, coro, timeout: float | None = None):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    async def _shutdown(self) -> None:
        if self._server is not None:
            self._server.close()
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    def _stop_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        if not self._thread.is_alive():
            self._loop.close()

    async def _listen(self) -> asyncio.Server:
        tries = 1 if self.requested_port == 0 else PORT_TRIES
        for offset in range(tries):
            try:
                return await asyncio.start_server(
                    self._serve, self.host, self.requested_port + offset, limit=MAX_HEAD_BYTES
                )
            except OSError as exc:
                if exc.errno != errno.EADDRINUSE or offset == tries - 1:
                    raise
        raise AssertionError("unreachable")

    def _choose(self, head: RequestHead) -> Worker | None:
        with self._lock:
            if not self.workers:
                return None
            if head.upgrade:  # fewest tabs; among those, the one given fewest connections
                worker = min(self.workers, key=lambda w: (w.tabs, w.routed))
                worker.tabs += 1
            else:
                worker = self.workers[next(self._turn) % len(self.workers)]
            worker.routed += 1
            return worker

    def _dropped(self) -> None:
        with self._lock:
            self.dropped += 1

    def _release(self, worker: Worker) -> None:
        with self._lock:
            worker.tabs -= 1

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            try:
                raw = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), HEAD_TIMEOUT)
            except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, TimeoutError):
                return
            head = parse_head(raw)
            if head is None:
                writer.write(_response(400, "Bad Request", "not an HTTP/1.x request\n"))
                return
            if head.path in (STATUS_PATH, STATUS_PATH + ".json"):
                writer.write(await self._status(head))
                return
            await self._pass_on(head, reader, writer)
        except (ConnectionError, OSError):
            pass
        finally:
            writer.close()

    async def _pass_on(
        self, head: RequestHead, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
    ) -> None:
        worker = self._choose(head)
        if worker is None:
            writer.write(_response(503, "Service Unavailable", "no worker is running\n"))
            return
        try:
            try:
                to_reader, to_writer = await asyncio.open_connection(worker.host, worker.port)
            except OSError:
                writer.write(_response(502, "Bad Gateway", f"{worker.name} is not answering\n"))
                return
            to_writer.write(head.raw)  # what the tab sent after it follows in _both_ways
            try:
                await _both_ways(
                    reader, writer, to_reader, to_writer, self.send_timeout, self._dropped
                )
            finally:
                to_writer.close()
        finally:
            if head.upgrade:
                self._release(worker)

    async def _status(self, head: RequestHead) -> bytes:
        """Every worker's status page, asked with the tab's own head (its token), joined."""
        with self._lock:
            workers = list(self.workers)
        answers = await asyncio.gather(
            *(_fetch(w, with_connection_close(head.raw)) for w in workers)
        )
        for status, body in answers:
            if status != 200:  # the token was refused: every worker says the same
                return _response(status, "Forbidden" if status == 403 else "Error", body)
        json_page = head.path.endswith(".json")
        if json_page:
            try:
                pages = [json.loads(body) for _, body in answers]
            except ValueError:
                return _response(502, "Bad Gateway", "a worker answered no JSON\n")
            joined = json.dumps({"workers": [
                {"worker": w.name, "tabs": w.tabs, **page}
                for w, page in zip(workers, pages, strict=True)
            ]})  # fmt: skip
            return _response(200, "OK", joined + "\n", "application/json")
        tabs = sum(w.tabs for w in workers)
        lines = [f"formation-playground: {tabs} tabs over {len(workers)} worker processes"]
        for w, (_, body) in zip(workers, answers, strict=True):
            lines.append(f"[{w.name}] " + body.rstrip("\n").replace("\n", f"\n[{w.name}] "))
        return _response(200, "OK", "\n".join(lines) + "\n")


async def _both_ways(
    reader: asyncio.StreamReader,
    writer: asyncio.StreamWriter,
    to_reader: asyncio.StreamReader,
    to_writer: asyncio.StreamWriter,
    send_timeout: float,
    on_drop: Callable[[], None],
) -> None:
    """Copy both directions until either side closes, or a side has read nothing for
    ``send_timeout`` s (then both are aborted)."""

    async def copy(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
        while data := await src.read(_CHUNK):
            dst.write(data)
            # A tab that stops reading stops its worker's socket too, and the worker's guard
            # drops it (security.py). While this waits the front reads nothing more from the
            # worker, so it would not see that: it gives up a little later by itself.
            try:
                await asyncio.wait_for(dst.drain(), send_timeout)
            except TimeoutError:
                dst.transport.abort()
                on_drop()
                return

    tasks = [asyncio.ensure_future(copy(reader, to_writer)),
             asyncio.ensure_future(copy(to_reader, writer))]  # fmt: skip
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, ConnectionError, OSError):
                await task


async def _fetch(worker: Worker, head: bytes) -> tuple[int, str]:
    """(HTTP status, body) of ``head`` asked of ``worker``; 502 when it does not answer."""
    try:
        reader, writer = await asyncio.wait_for(
            asyncio.open_connection(worker.host, worker.port), STATUS_TIMEOUT
        )
        try:
            writer.write(head)
            raw = await asyncio.wait_for(reader.read(), STATUS_TIMEOUT)
        finally:
            writer.close()
    except (OSError, TimeoutError):
        return 502, f"{worker.name} is not answering\n"
    top, _, body = raw.partition(b"\r\n\r\n")
    try:
        status = int(top.split(b" ", 2)[1])
    except (IndexError, ValueError):
        return 502, f"{worker.name} answered no HTTP\n"
    return status, body.decode("utf-8", "replace")


def _response(status: int, reason: str, body: str, kind: str = "text/plain") -> bytes:
    data = body.encode()
    return (
        f"HTTP/1.1 {status} {reason}\r\nContent-Type: {kind}; charset=utf-8\r\n"
        f"Content-Length: {len(data)}\r\nConnection: close\r\n\r\n"
    ).encode() + data
