"""The report's slow side jobs in worker processes while the caller goes on (``badminton compare``).

A figure costs 0.2-0.4 s of matplotlib (layout, rasterizing, PNG) and importing matplotlib
0.5 s more; the Rerun recording imports rerun (about 0.7 s); the optimum of eq. (9) imports
cvxpy and solves a few dozen QPs; the model-free learners train for seconds and need nothing
of what the caller computes meanwhile. Done one after another they leave the second core
idle while the caller waits. :class:`Background` hands them to worker processes (forked where
the platform can, so they start with the caller's imports, and die with it) and the caller
goes on; leaving the ``with`` block waits for every job and re-raises the first failure.
Leaving it on an exception (Ctrl-C, a failed job) kills the workers: a training in one of
them is not waited for.

Each worker has its own queue and is forked at its first job, so a worker started late
inherits what the caller imported by then. ``compare`` starts both at once: the learners
they train first (the paper's on the time-optimal task, the switching learner) need only
the twin, which the caller has imported.

A job is a function and its arguments. The function may be named as ``"module:function"``,
so that the caller never imports the module (and matplotlib, rerun or cvxpy with it). The
arguments are copied when the job is handed over (``copy.deepcopy``; the pool then sends
them to the worker), so the caller may change them afterwards; the result is the same as
calling the function here (``Background(parallel=False)`` does). No file is involved.
"""

from __future__ import annotations

import copy
import importlib
from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, Future
from concurrent.futures import wait as wait_for
from types import TracebackType
from typing import Any

from badminton_twin.study.backends import process_pool

Target = Callable[..., Any] | str


def _resolve(target: Target) -> Callable[..., Any]:
    if callable(target):
        return target
    module, _, name = target.partition(":")
    fn: Callable[..., Any] = getattr(importlib.import_module(module), name)
    return fn


def _run(target: Target, args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
    return _resolve(target)(*args, **kwargs)


class Background:
    """Jobs in ``workers`` worker processes (or here, when ``parallel`` is False).

    Each worker has its own queue (a pool of one process, forked at its first job):
    :meth:`submit_on` names the worker, :meth:`submit` takes the one with the fewest jobs
    not yet done (the first of them on a tie)."""

    def __init__(self, parallel: bool = True, workers: int = 2) -> None:
        self._pools: list[Any] = [None] * workers if parallel else []
        self._queued: list[list[Future[Any]]] = [[] for _ in self._pools]
        self._pending: list[Future[Any]] = []

    def submit(self, target: Target, *args: Any, **kwargs: Any) -> Future[Any]:
        """``target(*args, **kwargs)`` in the least busy worker (or now); its future result."""
        if not self._pools:
            done: Future[Any] = Future()
            done.set_result(_resolve(target)(*args, **kwargs))
            self._pending.append(done)
            return done
        busy = [sum(not f.done() for f in q) for q in self._queued]
        return self.submit_on(busy.index(min(busy)), target, *args, **kwargs)

    def submit_on(self, worker: int, target: Target, *args: Any, **kwargs: Any) -> Future[Any]:
        """:meth:`submit` to worker ``worker`` (0, 1, ...): its jobs run in the order given."""
        if not self._pools:
            return self.submit(target, *args, **kwargs)
        if self._pools[worker] is None:  # forked now, with what this process imported by now
            self._pools[worker] = process_pool(1)
        fut: Future[Any] = self._pools[worker].submit(
            _run, target, copy.deepcopy(args), copy.deepcopy(kwargs)
        )
        self._queued[worker].append(fut)
        self._pending.append(fut)
        return fut

    def run_here(self, target: Target, *args: Any, **kwargs: Any) -> Any:
        """``target(*args, **kwargs)`` in this process, now (a job named ``"module:function"``
        imports its module only now): for a job that has this process to itself at the end."""
        return _run(target, args, kwargs)

    def draw(self, target: Target, *args: Any, **kwargs: Any) -> None:
        """A job whose result is a file (a figure): waited for when the block ends."""
        self.submit(target, *args, **kwargs)

    def wait(self) -> None:
        """Wait for every job; a failure is raised here as soon as it happens (the first
        submitted of those failed by then), not after the jobs still running."""
        pending, self._pending = self._pending, []
        wait_for(pending, return_when=FIRST_EXCEPTION)
        for fut in pending:
            if fut.done() and not fut.cancelled() and fut.exception() is not None:
                fut.result()
        for fut in pending:
            fut.result()

    def close(self, cancel: bool = False) -> None:
        """Shut the workers down; ``cancel``: drop the queued jobs and kill the running ones."""
        pools, self._pools = [p for p in self._pools if p is not None], []
        for pool in pools if cancel else ():  # the executor cannot stop a running job (Python < 3.14)
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.kill()
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=cancel)

    def __enter__(self) -> Background:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        failed = kind is not None
        try:
            if not failed:
                failed = True  # until every job is done
                self.wait()
                failed = False
        finally:
            self.close(cancel=failed)
