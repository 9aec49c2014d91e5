"""The server's side of its worker processes (:mod:`hmjax.serve.worker`).

:class:`WorkerPool` starts the workers, hands each new stream to the one with the fewest
streams, and supervises them: a worker that dies is replaced at once (its streams end with
1011; the others go on), and a replacement that fails to start is started again after a
wait that doubles from ``restart_s[0]`` up to ``restart_s[1]``, for as long as it takes;
the pool never stays short. Calls are coroutines: a request is written to the worker's
stdin and its answer, matched by id, resolves the call.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import logging
import sys

import numpy as np

from hmjax.serve.config import ServeError
from hmjax.serve.errors import TRY_AGAIN, RequestError, WorkerError
from hmjax.serve.wire import HEAD, frame

__all__ = ["Worker", "WorkerError", "WorkerPool"]

log = logging.getLogger("hmjax.serve")
#: Seconds a worker may take to load and compile its models.
START_TIMEOUT_S = 600.0


class Worker:
    """One worker process; ``state``: ``starting``, ``ready``, ``failed`` (its start) or
    ``dead`` (after it ran)."""

    def __init__(self, models: list[str], warm_lags: tuple[float, ...]):
        self.models, self.warm_lags = models, list(warm_lags)
        self.process: asyncio.subprocess.Process | None = None
        self.streams = 0
        self.alive = False
        self.state = "starting"
        self._ids = itertools.count()
        self._pending: dict[int, asyncio.Future] = {}
        self._reader: asyncio.Task | None = None
        self.on_death = None  # called with the worker when its process dies unasked
        self._stopping = False

    async def start(self) -> float:
        """Start the process and wait until its models are warm; the seconds it took.

        Raises:
            ServeError: the process exited, failed to load the models or took longer than
                :data:`START_TIMEOUT_S` (it is stopped).
        """
        self.process = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "hmjax.serve.worker",
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
        )  # fmt: skip
        why = "it exited (see its log above)"
        try:
            self.process.stdin.write(frame({"models": self.models, "warm_lags": self.warm_lags}))
            await self.process.stdin.drain()
            answer = await asyncio.wait_for(self._read_frame(), START_TIMEOUT_S)
        except ConnectionError:
            answer = None
        except TimeoutError:
            answer, why = None, f"no answer within {START_TIMEOUT_S:g} s"
        except BaseException:  # cancelled: the pool is stopping
            await self.stop()
            raise
        if answer is None or not answer[0].get("ready"):
            why = answer[0].get("failed") if answer else why
            self.state = "failed"
            await self.stop()
            raise ServeError(f"a worker process could not load the models: {why}")
        self.alive, self.state = True, "ready"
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
        self.alive, self.state = False, "dead"
        for future in self._pending.values():
            if not future.done():
                future.set_exception(WorkerError("the worker process died"))
        self._pending.clear()
        if not self._stopping and self.on_death is not None:
            self.on_death(self)

    async def call(self, op: str, payload: bytes = b"", **args) -> tuple[dict, bytes]:
        """Run ``op`` in the worker; its ``(header, payload)``.

        Raises:
            hmjax.serve.errors.RequestError: the client's mistake (its code kept).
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
            error = RequestError(header["error"])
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
            await asyncio.wait_for(self.process.wait(), 10 if self.state == "ready" else 0)
        except (TimeoutError, ConnectionError):
            with contextlib.suppress(ProcessLookupError):
                self.process.kill()
            await self.process.wait()
        if self._reader is not None:
            await self._reader


def angles(data: bytes) -> np.ndarray:
    return np.frombuffer(data, "<f4").reshape(-1, 3)


class WorkerPool:
    """``count`` workers of the same models, supervised.

    Args:
        models: model files.
        warm_lags: lags each worker compiles and calibrates at start.
        count: workers (processes).
        restart_s: ``(first, longest)`` wait before starting again a replacement that
            failed to start.
    """

    def __init__(self, models: list[str], warm_lags: tuple[float, ...], count: int,
                 restart_s: tuple[float, float] = (1.0, 30.0)):  # fmt: skip
        self.models, self.warm_lags = models, tuple(warm_lags)
        self.restart_s = restart_s
        self.workers = [Worker(models, warm_lags) for _ in range(count)]
        self.warm_s = 0.0
        self.restarts = 0  # replacements started, failed ones included
        self._supervisors: set[asyncio.Task] = set()

    async def start(self) -> None:
        """Start every worker; any failure here stops them all (a model that cannot load
        at start-up is the user's to fix, not to retry)."""
        try:
            self.warm_s = max(await asyncio.gather(*(w.start() for w in self.workers)))
        except BaseException:
            await self.stop()
            raise
        for w in self.workers:
            w.on_death = self._replace

    @property
    def complete(self) -> bool:
        """Whether every worker is ready."""
        return all(w.alive for w in self.workers)

    def pick(self) -> Worker:
        """The live worker with the fewest streams.

        Raises:
            hmjax.serve.errors.RequestError: code 1013 while no worker is alive.
        """
        alive = [w for w in self.workers if w.alive]
        if not alive:
            error = RequestError("busy: the compute workers are restarting; try again shortly")
            error.code = TRY_AGAIN
            raise error
        return min(alive, key=lambda w: w.streams)

    def _replace(self, old: Worker) -> None:
        """Supervise the replacement of a worker whose process died (its streams have
        failed with 1011)."""
        code = old.process.returncode if old.process else None
        log.error("worker process %s died (exit %s); starting a new one", old.pid, code)
        task = asyncio.create_task(self._supervise(self.workers.index(old), old))
        self._supervisors.add(task)
        task.add_done_callback(self._supervisors.discard)

    async def _supervise(self, slot: int, old: Worker) -> None:
        """Start workers in ``slot`` until one is ready, waiting longer after each
        failure."""
        await old.stop()
        wait, longest = self.restart_s
        while True:
            new = self.workers[slot] = Worker(self.models, self.warm_lags)
            self.restarts += 1
            try:
                await new.start()
            except Exception as err:  # noqa: BLE001 - a start that failed is tried again
                new.state = "failed"
                log.error("%s; trying again in %.3g s", err, wait)
                await asyncio.sleep(wait)
                wait = min(2 * wait, longest)
                continue
            new.on_death = self._replace
            log.warning("worker process %s is ready in place of %s", new.pid, old.pid)
            return

    async def stop(self) -> None:
        for task in list(self._supervisors):
            task.cancel()
        await asyncio.gather(*self._supervisors, return_exceptions=True)
        await asyncio.gather(*(w.stop() for w in self.workers), return_exceptions=True)

    def describe(self) -> list[dict]:
        return [
            {"pid": w.pid, "alive": w.alive, "state": w.state, "streams": w.streams}
            for w in self.workers
        ]
