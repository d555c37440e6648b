"""Parameter sweeps (``pam-arm sweep``): many offline closed loops, on local processes or a
Dask cluster (:mod:`pam_arm_analysis.sweeps.engine`), written chunk by chunk so that a killed sweep
resumes. No ROS here.

The runs of a :class:`~pam_arm_analysis.sweeps.sweep_spec.SweepSpec` are numbered 0..R-1 (run g is
draw g mod D of point g div D). A chunk is a range of runs, the unit written to disk; it is
cut into tasks, the unit a worker runs (:func:`tasks`: a point's runs in the chunk, halved
while workers would be idle). A task's runs of one point go through
:func:`~pam_arm_analysis.loop.simulate.simulate_batch` together (a point with other gains, delay or
limit is another batch), each with its own δ factors (:func:`~pam_arm_analysis.sweeps.sweep_spec.
run_factors`); without draws each point is one run of :func:`~pam_arm_analysis.loop.simulate.
simulate`. A run's numbers depend on its spec, its point and its index only — never on
the chunk, the worker or the engine — so the table is the same bit for bit however it was
computed: the batch's runs do not interact, and each run's generator is spawned from the seed
by its global index.

Output folder ``DIR``:

* ``manifest.yaml`` — the spec (every default filled in), the seed, the numbers of points and
  runs, the columns, the versions; written first, so that a rerun with another spec is
  refused;
* ``chunks/RRRRRRRRR-SSSSSSSSS.parquet`` — runs [R, S), each written to a temporary file and
  renamed once complete, so a chunk file is whole or absent; a rerun computes only the runs no
  chunk holds;
* ``runs.parquet`` — every run, in run order, put together once all chunks are in.
"""

from __future__ import annotations

import bisect
import dataclasses
import os
import platform
from collections import Counter
from collections.abc import Callable
from functools import partial
from importlib import metadata
from pathlib import Path

import numpy as np
import yaml

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.simulate import BatchResult, simulate, simulate_batch
from pam_arm_analysis.sweeps.engine import Engine, check_counts, need_extra, progress_reporter
from pam_arm_analysis.sweeps.errors import OutputError
from pam_arm_analysis.sweeps.sweep_spec import SweepSpec, run_factors
from pam_arm_sim.plant import StateOutOfRange

__all__ = ["METRICS", "BATCH_METRICS", "FACTORS", "metric_names", "run_chunk", "sweep",
           "chunk_ranges", "tasks", "package_versions", "DEFAULT_CHUNK"]

#: The metrics simulate_batch accumulates on the fly (spec ``metrics: batch``), those that
#: ``pam-arm simulate`` computes too (its ``peak_integral`` is not among them).
BATCH_METRICS = tuple(f.name for f in dataclasses.fields(BatchResult)
                      if f.name not in ("factors", "settle", "metrics", "peak_integral"))
#: Every per-run figure of ``pam-arm simulate`` (spec ``metrics: all``, the default): the
#: scalar fields of :class:`~pam_arm_analysis.loop.metrics.Metrics` that are not settings.
METRICS = tuple(f.name for f in dataclasses.fields(metrics.Metrics)
                if f.name not in ("duration", "settle", "cutoff", "p0", "s_threshold",
                                  "e_tolerance", "steps"))
#: Bytes of traces a batch with every metric may hold: its runs are split to fit.
TRACE_BUDGET = 256 * 2**20
#: Columns of the δ_i scale factors of each run's true plant (δ_i / nominal δ_i).
FACTORS = tuple(f"factor_{i}" for i in range(1, 9))
#: Runs per chunk by default: wide enough for the batch's arrays to pay (the batch runs
#: ~4x more run-steps per second at 512 runs than at 32), short enough to lose little.
DEFAULT_CHUNK = 256
CHUNKS = "chunks"
MANIFEST = "manifest.yaml"
TABLE = "runs.parquet"


def metric_names(spec: SweepSpec) -> tuple[str, ...]:
    """The metric columns of a sweep's table, by its ``metrics`` key."""
    return METRICS if spec.metrics == "all" else BATCH_METRICS


def _batch(spec: SweepSpec, point: int, runs: np.ndarray) -> tuple[dict, np.ndarray]:
    """The draws ``runs`` of one point at once: metric → array, and their (8, R) factors.
    With every metric, in slices of runs whose traces fit :data:`TRACE_BUDGET`.
    """
    scenario = spec.scenario(point)
    factors = run_factors(spec, runs, scenario.plant.uncertainty)
    if spec.metrics != "all":
        result = simulate_batch(scenario, factors=factors, settle=spec.settle)
        return {name: getattr(result, name) for name in BATCH_METRICS}, factors
    width = max(1, TRACE_BUDGET // (6 * 8 * scenario.plant.steps))
    found = []
    for a in range(0, len(runs), width):
        found += simulate_batch(scenario, factors=factors[:, a:a + width], settle=spec.settle,
                                every_metric=True).metrics
    return {name: np.array([getattr(m, name) for m in found]) for name in METRICS}, factors


def _single(spec: SweepSpec, point: int) -> tuple[dict, np.ndarray]:
    """The one run of a point without draws, as ``pam-arm simulate`` runs it: a batch of one
    run is ~20x slower than the scalar loop, whose floats are the command's own.
    """
    scenario = spec.scenario(point)
    factors = run_factors(spec, np.array([point]), scenario.plant.uncertainty)
    names = metric_names(spec)
    try:
        found = metrics.compute(simulate(scenario), settle=spec.settle)
    except StateOutOfRange:
        # The batch does not stop a diverged run either: it shows in the run's own row.
        return {name: np.array([np.nan]) for name in names}, factors
    return {name: np.array([getattr(found, name)]) for name in names}, factors


def run_chunk(spec: SweepSpec, start: int, stop: int) -> dict:
    """Runs [start, stop) of ``spec`` → column name → numpy array, in run order.

    The draws of one point go through :func:`simulate_batch` together; a sweep without draws
    runs each point through :func:`simulate` (the choice is the spec's, never the chunk's, so
    a run's floats do not depend on the chunking). A plain function of picklable arguments:
    what a process pool or a Dask worker runs.
    """
    runs = np.arange(start, stop, dtype=np.int64)
    points, draws = np.divmod(runs, spec.runs_per_point)
    names = metric_names(spec)
    columns: dict[str, list] = {name: [] for name in names + FACTORS}
    for point in np.unique(points):
        if spec.draws:
            found, factors = _batch(spec, int(point), runs[points == point])
        else:
            found, factors = _single(spec, int(point))
        for name in names:
            columns[name].append(found[name])
        for i, name in enumerate(FACTORS):
            columns[name].append(factors[i])
    out = {"run": runs, "point": points, "draw": draws}
    for key, _ in spec.grid:
        out[key] = [spec.values(int(p))[key] for p in points]
    out.update({name: np.concatenate(parts) for name, parts in columns.items()})
    return out


def chunk_ranges(total: int, size: int, done: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Ranges of at most ``size`` runs covering [0, total) minus the ranges ``done``."""
    out, position = [], 0
    for start, stop in sorted(done) + [(total, total)]:
        for a in range(position, start, size):
            out.append((a, min(a + size, start)))
        position = max(position, stop)
    return out


def package_versions(extra: tuple[str, ...]) -> dict:
    """Python's version and those of the packages the numbers come from (and ``extra``)."""
    out = {"python": platform.python_version()}
    for name in ("pam-arm", "numpy", "pyarrow") + extra:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def _prepare(spec: SweepSpec, output: Path, versions: dict) -> None:
    """Create ``output`` with its manifest, or check that the one there is of this spec."""
    manifest = output / MANIFEST
    if manifest.exists():
        stored = yaml.safe_load(manifest.read_text()) or {}
        if stored.get("spec") != spec.to_dict():
            raise OutputError(f"{output} holds a sweep of another spec (see {manifest}): "
                              "give another --output")
        return
    if output.exists() and any(output.iterdir()):
        raise OutputError(f"{output} is not empty and holds no sweep: give another --output")
    (output / CHUNKS).mkdir(parents=True, exist_ok=True)
    columns = ["run", "point", "draw", *(k for k, _ in spec.grid), *metric_names(spec), *FACTORS]
    _atomic_write(manifest, yaml.safe_dump({
        "spec": spec.to_dict(), "seed": spec.seed, "points": spec.points, "runs": spec.runs,
        "columns": columns, "versions": versions}, sort_keys=False).encode())


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` then rename onto ``path``, the data synced first: a reader (or a rerun
    after a crash of the machine) sees the whole file or none.
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write(path: Path, data: bytes) -> None:
    _atomic(path, lambda tmp: tmp.write_bytes(data))


def _done(output: Path) -> list[tuple[int, int]]:
    """The run ranges of the chunk files already written. A chunk that cannot be read or
    holds the wrong number of rows (a disk that lost it) is set aside as ``*.bad`` and
    computed again.
    """
    import pyarrow.parquet as pq

    out = []
    for path in sorted((output / CHUNKS).glob("*.parquet")):
        start, _, stop = path.stem.partition("-")
        try:
            whole = pq.read_metadata(path).num_rows == int(stop) - int(start)
        except (OSError, ValueError):
            whole = False
        if whole:
            out.append((int(start), int(stop)))
        else:
            path.rename(path.with_suffix(".bad"))
    return out


def _write_chunk(output: Path, start: int, stop: int, columns: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(columns)
    _atomic(output / CHUNKS / f"{start:09d}-{stop:09d}.parquet",
            lambda tmp: pq.write_table(table, tmp))


def _assemble(spec: SweepSpec, output: Path) -> Path:
    """runs.parquet from the chunk files, in run order, every run exactly once, with the spec
    in the file's metadata (key ``pam_arm.sweep.spec``, YAML).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    paths = sorted((output / CHUNKS).glob("*.parquet"))
    table = pa.concat_tables([pq.read_table(p) for p in paths]).combine_chunks()
    if not np.array_equal(table.column("run").to_numpy(), np.arange(spec.runs)):
        raise OutputError(f"{output / CHUNKS}: the chunks do not hold runs 0..{spec.runs - 1} "
                          "exactly once")
    table = table.replace_schema_metadata(
        {"pam_arm.sweep.spec": yaml.safe_dump(spec.to_dict(), sort_keys=False)})
    _atomic(output / TABLE, lambda tmp: pq.write_table(table, tmp))
    return output / TABLE


def _run_range(spec: SweepSpec, bounds: tuple[int, int]) -> dict:
    """:func:`run_chunk` of runs ``bounds`` = (start, stop): one task of the engine."""
    return run_chunk(spec, *bounds)


def tasks(spec: SweepSpec, ranges: list[tuple[int, int]], slots: int) -> list[tuple[int, int]]:
    """The tasks of the chunks ``ranges``: each chunk cut where its points change (a point's
    draws are one batch whatever the task, so a cut there costs nothing and the progress bar
    moves point by point), then, while there are fewer tasks than ``slots`` (workers idle),
    the widest cut in two. Each task is a range of runs inside one chunk.
    """
    out = []
    for start, stop in ranges:
        edges = range(start - start % spec.runs_per_point + spec.runs_per_point, stop,
                      spec.runs_per_point)
        points = [start, *edges, stop]
        out += list(zip(points[:-1], points[1:]))
    while 0 < len(out) < slots:
        widest = max(range(len(out)), key=lambda i: out[i][1] - out[i][0])
        a, b = out[widest]
        if b - a < 2:
            break
        out[widest:widest + 1] = [(a, (a + b) // 2), ((a + b) // 2, b)]
    return out


def _joined(parts: list[dict]) -> dict:
    """The columns of consecutive tasks of one chunk as one chunk's (run order kept)."""
    return {name: (np.concatenate([p[name] for p in parts])
                   if isinstance(parts[0][name], np.ndarray)
                   else [v for p in parts for v in p[name]])
            for name in parts[0]}


def sweep(spec: SweepSpec, output: Path, workers: int | None = None, chunk_size: int | None = None,
          scheduler: str | None = None, dask_local: int | None = None, client=None,
          progress: Callable[[int, int], None] | bool = True) -> Path:
    """Run every run of ``spec`` not already in ``output`` and write ``output/runs.parquet``.

    Parameters
    ----------
    workers : int, optional
        Local processes (default: the CPU count); 1 runs in this process.
    chunk_size : int, optional
        Runs per chunk (a chunk is written as soon as it is done); default
        :data:`DEFAULT_CHUNK`. The chunks are cut into tasks (:func:`tasks`) spread over
        the workers.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``) to run the tasks on.
    dask_local : int, optional
        Start a Dask ``LocalCluster`` of this many single-threaded workers instead.
    client : distributed.Client, optional
        A Dask client of the caller's (takes precedence over the two above).
    progress : bool or callable
        True: a progress bar on stderr (runs/s, ETA), moved as each task ends; a callable
        gets (runs done, total).
    """
    chunk_size = DEFAULT_CHUNK if chunk_size is None else chunk_size
    check_counts(chunk_size=chunk_size)
    dask = bool(client is not None or scheduler or dask_local)
    need_extra("pam-arm sweep", ("pyarrow",) + (("tqdm",) if progress is True else ())
               + (("distributed",) if dask else ()))
    output = Path(output)
    with Engine(workers, scheduler, dask_local, client) as engine:
        _prepare(spec, output, package_versions(("dask", "distributed") if engine.dask else ()))
        for stale in (output / CHUNKS).glob(".*.tmp"):
            stale.unlink()  # a chunk being written when the last sweep was killed
        done = _done(output)
        ranges = chunk_ranges(spec.runs, chunk_size, done)
        work = tasks(spec, ranges, engine.slots)
        report, close = progress_reporter(progress, sum(b - a for a, b in done), spec.runs)
        try:
            _run_tasks(spec, output, engine, ranges, work, report)
        finally:
            close()
    return _assemble(spec, output)


def _run_tasks(spec: SweepSpec, output: Path, engine: Engine, ranges: list, work: list,
               report: Callable[[int], None]) -> None:
    """Every task of ``work`` on the engine; each chunk of ``ranges`` written as soon as its
    tasks are all done.
    """
    starts = [a for a, _ in ranges]
    chunk_of = [bisect.bisect_right(starts, start) - 1 for start, _ in work]
    parts: dict[int, dict[int, dict]] = {c: {} for c in range(len(ranges))}
    expected = Counter(chunk_of)
    for i, columns in engine.as_completed(partial(_run_range, spec), work):
        c = chunk_of[i]
        parts[c][i] = columns
        report(work[i][1] - work[i][0])
        if len(parts[c]) == expected[c]:
            _write_chunk(output, *ranges[c], _joined([parts[c][j] for j in sorted(parts[c])]))
            del parts[c]
