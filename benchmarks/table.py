"""``make bench``: every benchmark run once, what each prints written to ``docs/speed.md``
with the commit it measured, the date, the machine's cores and its load at the start.

The README's Speed section quotes figures dated by the commit they were measured at; this
page is where a fresh measurement lands, word for word as the scripts print it (each prints
its floor, measured in the same run, beside its figures), so the two can be compared.

    .venv/bin/python benchmarks/table.py [--only offline graph ...] [--output docs/speed.md]
"""

from __future__ import annotations

import argparse
import datetime
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The benchmarks ``make bench`` runs, in order.
BENCHMARKS = ("offline", "graph", "recorder", "bridge", "sweep", "report")


def _commit() -> str:
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "log", "-1", "--format=%h %ad",
                               "--date=short"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--",
                                "pam_arm*", "benchmarks"], capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"
    return head.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")


def _run(name: str) -> tuple[str, float, float, int]:
    """(what the benchmark printed, load average at its start, seconds it took, exit code)."""
    load = os.getloadavg()[0]
    start = time.monotonic()
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / f"{name}.py")],
                          capture_output=True, text=True, cwd=ROOT)
    out = done.stdout + (f"\n(exit code {done.returncode}: {done.stderr.strip()[-500:]})"
                         if done.returncode else "")
    return out.rstrip(), load, time.monotonic() - start, done.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=BENCHMARKS, help="run these alone")
    ap.add_argument("--output", type=Path, default=ROOT / "docs" / "speed.md")
    args = ap.parse_args()
    names = args.only or BENCHMARKS
    commit = _commit()
    lines = ["# Speed, as `make bench` printed it", "",
             f"Commit {commit}; measured {datetime.date.today().isoformat()} on "
             f"{os.cpu_count()} cores. Each benchmark prints its floor (bare rclpy, plain "
             "Python or the C-like limit) measured in the same run; see the README's Speed "
             "section for what each figure means.", ""]
    failed = 0
    for name in names:
        print(f"bench: {name} ...", flush=True)
        out, load, took, code = _run(name)
        failed += code != 0
        print(out, flush=True)
        lines += [f"## {name}", "",
                  f"`benchmarks/{name}.py`, load average {load:.1f} at the start, {took:.0f} s.",
                  "", "```text", out, "```", ""]
    args.output.write_text("\n".join(lines))
    print(f"bench: written to {args.output}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
