"""Where the independent tasks of a sweep or a tuning run: in this process, on local
processes, or on a Dask cluster; and their progress bar. No ROS here.

An :class:`Engine` is opened once and given many rounds of tasks (a sweep hands it all its
chunks in one round, the tuner one round per generation of the optimizer), so the processes
or the cluster start once. A task is ``fn(item)`` with ``fn`` a picklable callable (a
module-level function, a ``functools.partial`` of one, a method of a frozen dataclass): what
a process pool or a Dask worker can run. Results never depend on where a task ran.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from pam_arm_analysis.sweeps.errors import ExtraMissing, SchedulerError, SpecError
from pam_arm_common.schema import require

__all__ = ["Engine", "check_counts", "need_extra", "progress_reporter", "CONNECT_TIMEOUT"]

#: Seconds to reach a Dask scheduler before giving up (distributed's own default is 30 s);
#: a scheduler on the network answers well within this.
CONNECT_TIMEOUT = 5.0


def need_extra(what: str, modules: tuple[str, ...]) -> None:
    """ExtraMissing, naming the extra to install, unless every module imports."""
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            raise ExtraMissing(f"{what} needs {name}, of the sweep extra: "
                               "pip install 'pam-arm[sweep]'") from None


def check_counts(**options) -> None:
    """SpecError unless every option given (not None) is an integer >= 1; the options are
    named as on the command line (``workers`` → ``--workers``).
    """
    for name, value in options.items():
        ok = value is None or (isinstance(value, int) and not isinstance(value, bool)
                               and value >= 1)
        require(ok, f"--{name.replace('_', '-')}", value, "must be an integer >= 1", SpecError)


class Engine:
    """Runs rounds of tasks here (one worker), on a process pool (``workers`` > 1), or on
    Dask (a ``client`` of the caller's, a ``scheduler`` address, or a ``LocalCluster`` of
    ``dask_local`` single-threaded workers). A context manager: :meth:`close` on exit stops
    what it started; on an error or Ctrl-C no queued task of a local pool is started.
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 dask_local: int | None = None, client=None) -> None:
        check_counts(workers=workers, dask_local=dask_local)
        self.dask = bool(client is not None or scheduler or dask_local)
        self.workers = 1 if self.dask else workers or os.cpu_count() or 1
        self._scheduler, self._dask_local = scheduler, dask_local
        self._client, self._owned = client, None
        self._pool = None

    def __enter__(self) -> Engine:
        if self.dask and self._client is None:
            # Connected now, so that an unreachable scheduler is said before anything runs.
            self._client, self._owned = _dask_client(self._scheduler, self._dask_local)
        return self

    @property
    def slots(self) -> int:
        """How many tasks run at once: the local workers, or the Dask workers' threads."""
        if self.dask and self._client is not None:
            return max(1, sum(self._client.nthreads().values()))
        return self.workers

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._owned is not None:
            self._client.close()
            self._owned.close()
            self._client = self._owned = None

    def as_completed(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, object]]:
        """(index of the item, ``fn(item)``) for every item, as each task finishes (in item
        order with one worker, computed as the caller asks for them).
        """
        if self.dask:
            yield from self._on_dask(fn, items)
        elif self.workers <= 1:
            for i, item in enumerate(items):
                yield i, fn(item)
        else:
            yield from self._on_pool(fn, items)

    def map(self, fn: Callable, items: Sequence,
            done: Callable[[int], None] | None = None) -> list:
        """``[fn(item) for item in items]``, the tasks spread over the workers; ``done(1)``
        after each one finishes.
        """
        out: list = [None] * len(items)
        for i, result in self.as_completed(fn, items):
            out[i] = result
            if done is not None:
                done(1)
        return out

    def _on_pool(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, object]]:
        if self._pool is None:
            import multiprocessing

            # spawn, not fork: the progress bar's thread must not be forked into the workers.
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context("spawn"))
        pending = {self._pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    yield pending.pop(future), future.result()
        finally:
            for future in pending:
                future.cancel()

    def _on_dask(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, object]]:
        from distributed import as_completed

        if self._client is None:
            self._client, self._owned = _dask_client(self._scheduler, self._dask_local)
        futures = {self._client.submit(fn, item, pure=False): i for i, item in enumerate(items)}
        for future in as_completed(futures):
            yield futures[future], future.result()
            future.release()


def _dask_client(scheduler: str | None, dask_local: int | None):
    """(client, the LocalCluster it owns or None)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT), None
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                                 f"{CONNECT_TIMEOUT:g} s ({exc}): start one there, or check "
                                 "the address") from None
    cluster = LocalCluster(n_workers=dask_local, threads_per_worker=1, host="127.0.0.1",
                           dashboard_address=None)
    return Client(cluster), cluster


def progress_reporter(progress, done: int, total: int, unit: str = "run"):
    """(update(n), close(keep=True)) for a tqdm bar on stderr (``progress`` True), a callback
    ``progress(done, total)``, or nothing (False). ``close(False)`` wipes the bar from a
    terminal: an error line then stands alone.
    """
    if callable(progress):
        state = [done]

        def update(n: int) -> None:
            state[0] += n
            progress(state[0], total)
        return update, lambda keep=True: None
    if not progress:
        return (lambda n: None), (lambda keep=True: None)
    from tqdm import tqdm

    bar = tqdm(total=total, initial=done, unit=unit, file=sys.stderr, smoothing=0.1,
               dynamic_ncols=True)

    def close(keep: bool = True) -> None:
        bar.leave = keep
        bar.close()
    return bar.update, close
