"""Independent work on this machine's cores or on an existing Dask distributed cluster.

Sweeps (a scenario's variants × repeats), tuning (a generation of candidates) and
identification (a generation of parameter sets) are independent pieces of work. Here
they run on all local cores by default: the batch engine and the driven model are numba
``prange`` loops over their runs. With ``--scheduler ADDRESS`` they go to a Dask
distributed scheduler instead (:class:`DaskMapper`): the work is cut into chunks, one task
each, submitted at once and streamed back as they finish, with a progress bar; a task whose
worker dies is run again on another (Dask reschedules a lost worker's tasks, up to its
``distributed.scheduler.allowed-failures``), one that raises is retried ``retries`` times.

Results are the local run's to the bit: a batch's run does not depend on which batch it is
flown in (engine/batch.py: each run its own parameters, set points and noise streams), so
:func:`simulate_chunked` cuts the runs into chunks, flies each anywhere, and joins them in
the original order (:func:`join_results`: the per-exposure mocap arrays padded as the
batch pads them).

Workers need this package installed (the same version) and import it themselves; each
task carries its runs (the scenario's arrays, about 90 kB per 5 s run) and returns its
results. A worker's kernels use all of its machine's cores: run one single-threaded
worker per machine (``dask worker ADDRESS --nworkers 1 --nthreads 1``).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from tqdm import tqdm

from flapping_sil.engine.batch import EngineSettings, RunSpec, simulate
from flapping_sil.engine.results import Results

__all__ = ["DaskMapper", "LocalMapper", "Mapper", "SchedulerError", "join_results", "open_mapper", "simulate_chunked"]

#: fn and the argument tuples of its calls -> the results, in order.
Mapper = Callable[[Callable[..., Any], Sequence[tuple]], list]


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached or used; the message says what to check."""


class LocalMapper:
    """Every call here, one after another (each call is itself parallel over the cores)."""

    workers = 1

    def __call__(self, fn: Callable[..., Any], items: Sequence[tuple]) -> list:
        return [fn(*item) for item in items]


class DaskMapper:
    """Calls as tasks on the Dask scheduler at ``address`` (or an existing ``client``).

    ``retries``: times a task that raised is run again; ``progress``: a bar over the tasks
    as they come back (stderr); ``desc``: its label."""

    def __init__(self, address: str | None = None, *, client: Any = None, retries: int = 2,
                 progress: bool = True, desc: str = "tasks", timeout_s: float = 10.0) -> None:
        from dask.distributed import Client

        self._owns_client = client is None
        if client is None:
            if not address:
                raise SchedulerError("no scheduler address given (tcp://HOST:PORT)")
            try:
                client = Client(address, timeout=f"{timeout_s}s")
            except (OSError, TimeoutError) as exc:
                raise SchedulerError(f"cannot reach the Dask scheduler at {address} ({exc}); start one with "
                                     "'dask scheduler' and its workers with 'dask worker ADDRESS', or leave "
                                     "out --scheduler to run here") from None
        self.client = client
        self.retries = retries
        self.progress = progress
        self.desc = desc

    @property
    def workers(self) -> int:
        return max(1, len(self.client.scheduler_info()["workers"]))

    def __call__(self, fn: Callable[..., Any], items: Sequence[tuple]) -> list:
        from dask.distributed import as_completed

        futures = [self.client.submit(fn, *item, retries=self.retries, pure=False) for item in items]
        with tqdm(total=len(futures), desc=self.desc, disable=not self.progress, leave=False) as bar:
            for _ in as_completed(futures):
                bar.update(1)
        return self.client.gather(futures)

    def close(self) -> None:
        """Disconnect a client this mapper opened (the cluster keeps running)."""
        if self._owns_client:
            self.client.close()


def _simulate_part(runs: Sequence[RunSpec], n_ticks: int, settings: EngineSettings) -> Results:
    return simulate(runs, n_ticks, settings, progress=False)


def join_results(parts: Sequence[Results]) -> Results:
    """Chunks' results as one batch's, runs in the chunks' order."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    if any(p.names != first.names or not np.array_equal(p.time, first.time) for p in parts):
        raise ValueError("the chunks do not share signals and time base")
    width = max(p.mocap["stamp"].shape[1] for p in parts)
    fills = {"stamp": np.inf, "arrival": np.inf, "valid": False, "measurement": np.nan}

    def padded(name: str, array: np.ndarray) -> np.ndarray:
        extra = width - array.shape[1]
        if not extra:
            return array
        pad = [(0, 0), (0, extra)] + [(0, 0)] * (array.ndim - 2)
        return np.pad(array, pad, constant_values=fills[name])

    mocap = {name: np.concatenate([padded(name, p.mocap[name]) for p in parts]) for name in first.mocap}
    return Results(time=first.time, names=first.names, data=np.concatenate([p.data for p in parts]), mocap=mocap,
                   metadata=[m for p in parts for m in p.metadata], settings=first.settings)


def simulate_chunked(runs: Sequence[RunSpec], n_ticks: int, settings: EngineSettings, mapper: Mapper,
                     chunks: int | None = None) -> Results:
    """:func:`flapping_sil.engine.batch.simulate` in ``chunks`` pieces through ``mapper``
    (default: two per worker, so a slow or lost worker holds back little)."""
    n = len(runs)
    if n == 0:
        raise ValueError("no runs to fly")
    chunks = min(n, chunks or 2 * getattr(mapper, "workers", 1))
    size = math.ceil(n / chunks)
    parts = [tuple(runs[i:i + size]) for i in range(0, n, size)]
    return join_results(mapper(_simulate_part, [(part, n_ticks, settings) for part in parts]))


@contextmanager
def open_mapper(scheduler: str | None, desc: str = "tasks") -> Iterator[Mapper | None]:
    """None (run here) without a scheduler address, else a :class:`DaskMapper` on it,
    disconnected afterwards."""
    if not scheduler:
        yield None
        return
    mapper = DaskMapper(scheduler, desc=desc)
    try:
        yield mapper
    finally:
        mapper.close()
