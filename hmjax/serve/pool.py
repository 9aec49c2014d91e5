"""The server's side of its worker processes (:mod:`hmjax.serve.worker`).

:class:`WorkerPool` starts the workers, hands each new stream to the one with the fewest
streams, and restarts a worker that dies (its streams end with 1011; the others go on).
Calls are coroutines: a request is written to the worker's stdin and its answer, matched
by id, resolves the call.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import sys

import numpy as np

from hmjax.serve import protocol as p
from hmjax.serve.config import ServeError
from hmjax.serve.protocol import WorkerError
from hmjax.serve.wire import HEAD, frame

__all__ = ["Worker", "WorkerError", "WorkerPool"]

log = logging.getLogger("hmjax.serve")
#: Seconds a worker may take to load and compile its models.
START_TIMEOUT_S = 600.0


class Worker:
    """One worker process."""

    def __init__(self, models: list[str], warm_lags: tuple[float, ...]):
        self.models, self.warm_lags = models, list(warm_lags)
        self.process: asyncio.subprocess.Process | None = None
        self.streams = 0
        self.alive = False
        self._ids = itertools.count()
        self._pending: dict[int, asyncio.Future] = {}
        self._reader: asyncio.Task | None = None
        self.on_death = None  # called with the worker when its process dies unasked
        self._stopping = False

    async def start(self) -> float:
        """Start the process and wait until its models are warm; the seconds it took."""
        self.process = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "hmjax.serve.worker",
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
        )  # fmt: skip
        self.process.stdin.write(frame({"models": self.models, "warm_lags": self.warm_lags}))
        await self.process.stdin.drain()
        answer = await asyncio.wait_for(self._read_frame(), START_TIMEOUT_S)
        if answer is None or not answer[0].get("ready"):
            why = answer[0].get("failed") if answer else "it exited (see its log above)"
            await self.stop()
            raise ServeError(f"a worker process could not load the models: {why}")
        self.alive = True
        self._reader = asyncio.create_task(self._read())
        return float(answer[0]["warm_s"])

    @property
    def pid(self) -> int | None:
        return self.process.pid if self.process else None

    async def _read_frame(self) -> tuple[dict, bytes] | None:
        try:
            n, m = HEAD.unpack(await self.process.stdout.readexactly(HEAD.size))
            header = json.loads(await self.process.stdout.readexactly(n))
            return header, (await self.process.stdout.readexactly(m)) if m else b""
        except (asyncio.IncompleteReadError, ConnectionError):
            return None

    async def _read(self) -> None:
        while (answer := await self._read_frame()) is not None:
            future = self._pending.pop(answer[0]["id"], None)
            if future is not None and not future.done():
                future.set_result(answer)
        self.alive = False
        for future in self._pending.values():
            if not future.done():
                future.set_exception(WorkerError("the worker process died"))
        self._pending.clear()
        if not self._stopping and self.on_death is not None:
            self.on_death(self)

    async def call(self, op: str, payload: bytes = b"", **args) -> tuple[dict, bytes]:
        """Run ``op`` in the worker; its ``(header, payload)``.

        Raises:
            hmjax.serve.protocol.RequestError: the client's mistake (its code kept).
            WorkerError: an internal error, or the worker is gone.
        """
        if not self.alive:
            raise WorkerError("the worker process died")
        rid = next(self._ids)
        future = asyncio.get_running_loop().create_future()
        self._pending[rid] = future
        self.process.stdin.write(frame({"id": rid, "op": op, **args}, payload))
        try:
            await self.process.stdin.drain()
        except ConnectionError:
            self._pending.pop(rid, None)
            raise WorkerError("the worker process died") from None
        header, data = await future
        if "error" in header:
            error = p.RequestError(header["error"])
            error.code = header["code"]
            raise error
        if "internal" in header:
            raise WorkerError(header["internal"])
        return header, data

    async def stop(self) -> None:
        self._stopping = True
        if self.process is None or self.process.returncode is not None:
            return
        self.alive = False
        try:
            self.process.stdin.close()
            await asyncio.wait_for(self.process.wait(), 10)
        except (TimeoutError, ConnectionError):
            self.process.kill()
            await self.process.wait()
        if self._reader is not None:
            await self._reader


def angles(data: bytes) -> np.ndarray:
    return np.frombuffer(data, "<f4").reshape(-1, 3)


class WorkerPool:
    """``count`` workers of the same models.

    Args:
        models: model files.
        warm_lags: lags each worker compiles and calibrates at start.
        count: workers (processes).
    """

    def __init__(self, models: list[str], warm_lags: tuple[float, ...], count: int):
        self.models, self.warm_lags = models, tuple(warm_lags)
        self.workers = [Worker(models, warm_lags) for _ in range(count)]
        self.warm_s = 0.0
        self._restarts: set[asyncio.Task] = set()

    async def start(self) -> None:
        try:
            self.warm_s = max(await asyncio.gather(*(w.start() for w in self.workers)))
        except BaseException:
            await self.stop()
            raise
        for w in self.workers:
            w.on_death = self._restart

    def pick(self) -> Worker:
        """The live worker with the fewest streams.

        Raises:
            hmjax.serve.protocol.RequestError: code 1013 while no worker is alive.
        """
        alive = [w for w in self.workers if w.alive]
        if not alive:
            error = p.RequestError("busy: the compute workers are restarting; try again shortly")
            error.code = p.TRY_AGAIN
            raise error
        return min(alive, key=lambda w: w.streams)

    def _restart(self, old: Worker) -> None:
        """Replace a worker whose process died (its streams have failed with 1011)."""
        log.error("worker process %s died (exit %s); starting a new one", old.pid,
                  old.process.returncode if old.process else None)  # fmt: skip
        new = Worker(self.models, self.warm_lags)

        async def run():
            await old.stop()
            await new.start()
            new.on_death = self._restart
            self.workers[self.workers.index(old)] = new

        task = asyncio.create_task(run())
        self._restarts.add(task)
        task.add_done_callback(self._restarts.discard)

    async def stop(self) -> None:
        for task in list(self._restarts):
            task.cancel()
        await asyncio.gather(*(w.stop() for w in self.workers), return_exceptions=True)

    def describe(self) -> list[dict]:
        return [{"pid": w.pid, "alive": w.alive, "streams": w.streams} for w in self.workers]
