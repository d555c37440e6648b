"""Speed of ``pam-arm sweep``: prints figures, asserts nothing (not a test).

On the paper's sines (eq. 32, STA, dt = 1 ms) with Monte Carlo draws (default 200 runs of
100 s: the issue's 10 000-run sweep is 50x that, too long for a shared 2-core machine):

1. the floor: :func:`pam_arm_analysis.loop.simulate.simulate_batch` called directly on the same
   chunks of runs, in this process (runs/s);
2. the sweep (spec ``metrics: batch``: the floor's own metrics) on 1 worker (in-process) and
   on 2 worker processes, written to parquet chunks and put together, in runs/s and as a
   ratio to the floor: the overhead (target <= 10 %) and the scaling from 1 to 2 workers;
   and on 1 worker with every metric (``metrics: all``, the default: traces kept, runs in
   slices that fit the trace budget, each run's metrics computed from its traces);
3. what N machines would give, from the measured per-worker rate and the fixed cost per
   chunk: T(R) ≈ ⌈R / (K·N·w)⌉ · (K / rate + c) for R runs in chunks of K on N machines of w
   workers, c = the sweep's time over the floor's per chunk.

Run: ``.venv/bin/python benchmarks/sweep.py [--runs 200] [--duration 100] [--chunk-size 100]``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from pam_arm_analysis.loop.simulate import simulate_batch
from pam_arm_analysis.sweeps.sweep import chunk_ranges, sweep
from pam_arm_analysis.sweeps.sweep_spec import parse, run_factors

OVERHEAD_TARGET = 0.10


def _spec(runs: int, duration: float, chosen: str = "batch"):
    return parse({"scenario": {"profile": "sines", "duration": duration},
                  "base": {"pam_arm_controller": {"law": "sta"}},
                  "grid": {"pam_arm_controller:sta.gain": [2.0]},
                  "draws": runs, "spread": 0.05, "seed": 0, "metrics": chosen})


def _floor(spec, chunk: int) -> float:
    """Wall time of simulate_batch alone on the sweep's chunks (the same runs and factors)."""
    scenario = spec.scenario(0)
    start = time.perf_counter()
    for a, b in chunk_ranges(spec.runs, chunk, []):
        factors = run_factors(spec, np.arange(a, b), scenario.plant.uncertainty)
        simulate_batch(scenario, factors=factors, settle=spec.settle)
    return time.perf_counter() - start


def _sweep(spec, chunk: int, workers: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        sweep(spec, Path(tmp) / "out", workers=workers, chunk_size=chunk, progress=False)
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="Monte Carlo runs (default 200)")
    parser.add_argument("--duration", type=float, default=100.0, help="run length [s] (100)")
    parser.add_argument("--chunk-size", type=int, default=100, help="runs per chunk (100)")
    parser.add_argument("--repeat", type=int, default=2,
                        help="repetitions of each measure, the best counts (default 2)")
    args = parser.parse_args()
    spec, chunk = _spec(args.runs, args.duration), args.chunk_size
    chunks = math.ceil(spec.runs / chunk)
    cpus, load = os.cpu_count(), os.getloadavg()[0]
    print(f"pam-arm sweep benchmark: Python {platform.python_version()}, numpy {np.__version__}, "
          f"{cpus} CPUs, load average {load:.2f} at the start"
          + (" (busy machine: figures are low)" if load > 0.5 * (cpus or 1) else ""))
    print(f"{spec.runs} runs of the sines, STA, {args.duration:g} s at 1 kHz, {chunks} chunks "
          f"of {chunk}\n")

    _floor(_spec(2, 11.0), 2)  # warm up: first calls pay for imports and caches
    # Rounds of the four measures interleaved, the best of each kept: the least disturbed by
    # the machine's other work, and a burst of it cannot fall on one measure alone.
    every_spec = _spec(args.runs, args.duration, "all")
    rounds = [(_floor(spec, chunk), _sweep(spec, chunk, 1), _sweep(spec, chunk, 2),
               _sweep(every_spec, chunk, 1)) for _ in range(args.repeat)]
    floor, one, two, every = (min(r[i] for r in rounds) for i in range(4))
    rate_floor, rate_one, rate_two = (spec.runs / w for w in (floor, one, two))
    steps = spec.runs * round(args.duration * 1000)
    print(f"{'':40}{'wall [s]':>9}{'runs/s':>9}{'vs floor':>10}")
    print(f"  floor: simulate_batch directly        {floor:9.2f}{rate_floor:9.2f}{1.0:9.2f}x"
          f"   ({steps / floor / 1e6:.2f}M run-steps/s)")
    for label, wall in (("sweep, 1 worker (in-process)", one), ("sweep, 2 worker processes", two),
                        ("sweep, 1 worker, metrics: all", every)):
        print(f"  {label:38}{wall:9.2f}{spec.runs / wall:9.2f}{floor / wall:9.2f}x")
    overhead = one / floor - 1.0
    print(f"\n  overhead of the sweep on 1 worker: {100 * overhead:+.1f} %   <= "
          f"{100 * OVERHEAD_TARGET:.0f} %: {'met' if overhead <= OVERHEAD_TARGET else 'MISSED'}")
    print(f"  scaling 1 → 2 workers: {rate_two / rate_one:.2f}x (2 cores shared with the machine's "
          "other work: at most 2x)")

    per_chunk = max(one - floor, 0.0) / chunks  # c: writing, assembling, bookkeeping
    # Runs/s of one worker on the numerics alone, for runs of the 100 s.
    worker_rate = rate_floor * args.duration / 100.0
    print(f"\n  per-worker rate {worker_rate:.2f} runs/s of 100 s, fixed cost per chunk c = "
          f"{1e3 * per_chunk:.0f} ms; projected for 100 s runs in chunks of K = {chunk}, "
          "w = 2 workers a machine:")
    print(f"  {'machines':>10}{'R = 10 000':>14}{'R = 50 000':>14}")
    for machines in (1, 4, 16, 64):
        row = [math.ceil(runs / (chunk * machines * 2)) * (chunk / worker_rate + per_chunk)
               for runs in (10_000, 50_000)]
        print(f"  {machines:>10}{row[0] / 60:10.1f} min{row[1] / 60:10.1f} min")

if __name__ == "__main__":
    main()
