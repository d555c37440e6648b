"""``pam-arm report`` on 60 s bags: prints figures, asserts nothing (not a test).

Records the paper's STA and CSMC on the steps for ``--seconds`` (default 60) through the
graph in lockstep (one process), then times, in the same run and alternating:

- the floor: the bag's bytes read and every chunk decompressed (zstd, in C), and the mcap
  library's own iteration over the same messages (what reading cost before);
- ``read_run`` on one bag;
- the whole report (read, measure, seven figures, Markdown, JSON) of one bag and of two.

Each figure is printed as seconds and as a ratio to the decompression floor of the same bag
measured right before it (the machine is shared: absolute times alone say little).

    .venv/bin/python benchmarks/report.py [--seconds 60] [--repeat 3]

Runs on a ROS domain of its own, on this machine only.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from pam_arm_common.isolation import claim_domain

DOMAIN = claim_domain()

from mcap.reader import make_reader  # noqa: E402

from pam_arm import graph  # noqa: E402
from pam_arm_analysis.loop.runs import read_run  # noqa: E402
from pam_arm_analysis.loop.scenarios import Scenario  # noqa: E402
from pam_arm_analysis.report import report  # noqa: E402
from pam_arm_bag.mcap_files import records  # noqa: E402
from pam_arm_common.ros.process import run  # noqa: E402


def record(folder: Path, law: str, seconds: float) -> Path:
    bag = folder / f"{law}_steps"
    scenario = Scenario.paper(law, "steps").with_parameters(plant={"duration": seconds})
    assert run(lambda context: graph.build(context, scenario.parameters(), record=bag)) == 0
    return bag


def decompress_floor(bag: Path) -> float:
    """Seconds to read the bag's files and decompress every chunk (no record parsed)."""
    start = time.perf_counter()
    for path in bag.glob("*.mcap"):
        for _ in records(path):
            pass
    return time.perf_counter() - start


def library_iteration(bag: Path) -> float:
    start = time.perf_counter()
    for path in bag.glob("*.mcap"):
        with open(path, "rb") as f:
            for _ in make_reader(f).iter_messages(log_time_order=False):
                pass
    return time.perf_counter() - start


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="sim time of each bag [s]")
    ap.add_argument("--repeat", type=int, default=3, help="alternating rounds")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(f"report benchmark: ROS domain {DOMAIN}; recording two {args.seconds:g} s bags")
        bags = [record(folder, law, args.seconds) for law in ("sta", "csmc")]
        rows: dict[str, list[float]] = {}
        for i in range(args.repeat):
            floor = decompress_floor(bags[0])
            figures = {
                "floor: read + decompress (1 bag)": floor,
                "mcap library iteration (1 bag)": library_iteration(bags[0]),
                "read_run (1 bag)": timed(lambda: read_run(bags[0])),
                "report, 1 bag": timed(lambda i=i: report(bags[:1], folder / f"one{i}")),
                "report, 2 bags": timed(lambda i=i: report(bags, folder / f"two{i}")),
            }
            for name, seconds in figures.items():
                rows.setdefault(name, []).append(seconds)
                rows.setdefault(name + " ratio", []).append(seconds / floor)
        print(f"{'figure':40s} {'median s':>9s} {'× floor':>9s}")
        for name in (k for k in rows if not k.endswith(" ratio")):
            print(f"{name:40s} {statistics.median(rows[name]):9.2f} "
                  f"{statistics.median(rows[name + ' ratio']):9.1f}")
        print("targets: one 60 s bag < 10 s, two < 15 s on 2 cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
