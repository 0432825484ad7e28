"""Where sweeps run: the one executor seam of every batch of simulations (the trials of
``vtt reproduce``, the candidate points of ``vtt calibrate``).

:func:`open_executor` gives a :class:`concurrent.futures.Executor`:

- ``scheduler`` given (``--scheduler ADDRESS``): a Dask ``distributed`` cluster's
  executor (the ``dist`` extra). Every worker needs this package installed, and the
  output directory must be on a file system the workers share (trials write their
  recordings there themselves);
- otherwise, ``jobs`` > 1: local worker processes, started with ``spawn`` (the same
  behaviour on every platform, and no forked MuJoCo state);
- otherwise: every task in the calling process, one after the other.

:func:`run_each` runs a function over items on it and returns the results in the
items' order: the callers never know which executor ran them.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Any, TypeVar

from vtt.experiments.errors import ExperimentError

T = TypeVar("T")
R = TypeVar("R")

#: How long to wait for a Dask scheduler to answer [s].
CONNECT_TIMEOUT = 30.0


class InlineExecutor(Executor):
    """Runs each task at ``submit``, in the calling process (``jobs`` = 1): the tasks'
    exceptions land in their futures, as on a pool."""

    def submit(self, fn: Callable[..., R], /, *args: Any, **kwargs: Any) -> Future[R]:
        future: Future[R] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - the caller reads it from the future
            future.set_exception(exc)
        return future


@contextmanager
def open_executor(jobs: int = 1, scheduler: str | None = None) -> Iterator[Executor]:
    """The executor of a sweep (module docstring); closed on leaving the block.

    Args:
        jobs: Local worker processes (ignored with ``scheduler``: the cluster has its own).
        scheduler: Address of a Dask scheduler, e.g. ``tcp://10.0.0.5:8786``.
    """
    if scheduler:
        try:
            import distributed  # the optional extra: only a cluster run needs it
        except ModuleNotFoundError as exc:
            raise ExperimentError(
                "--scheduler needs Dask distributed: pip install 'vtt-robot[dist]'"
            ) from exc
        try:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise ExperimentError(f"no Dask scheduler at {scheduler}: {exc}") from exc
        try:
            # pure=False: two equal tasks are two runs (each trial writes its own files).
            yield client.get_executor(pure=False)
        finally:
            client.close()
    elif jobs > 1:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            yield pool
    else:
        yield InlineExecutor()


def run_each(
    fn: Callable[[T], R],
    items: Sequence[T],
    executor: Executor,
    order: Sequence[int] | None = None,
    on_result: Callable[[int, R], None] | None = None,
    on_error: Callable[[int, BaseException], R] | None = None,
) -> list[R]:
    """``fn`` of every item on ``executor``; the results in the items' order.

    Args:
        order: Indices in the order to submit (e.g. longest first); default as given.
        on_result: Called with (index, result) as each one finishes (progress).
        on_error: Turns a task's exception into its result; without it, the first
            exception is raised.
    """
    order = range(len(items)) if order is None else order
    results: dict[int, R] = {}

    def collect(i: int, future: Future[R]) -> None:
        try:
            results[i] = future.result()
        except Exception as exc:
            if on_error is None:
                for other in pending:
                    other.cancel()
                raise
            results[i] = on_error(i, exc)
        if on_result is not None:
            on_result(i, results[i])

    pending: dict[Future[R], int] = {}
    for i in order:
        future = executor.submit(fn, items[i])
        if future.done():  # run at submit (in the calling process): report it now
            collect(i, future)
        else:
            pending[future] = i
    for future in as_completed(pending):
        collect(pending[future], future)
    return [results[i] for i in range(len(items))]
