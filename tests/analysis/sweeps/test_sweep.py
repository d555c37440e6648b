"""Parameter sweeps (pam_arm_analysis.sweeps.sweep, ``pam-arm sweep``): the same table whatever the
workers, chunks or engine; resume after a SIGKILL; spec errors; rows = direct simulate calls."""

from __future__ import annotations

import copy
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from pam_arm_analysis.loop import metrics  # noqa: E402
from pam_arm_analysis.loop.simulate import simulate  # noqa: E402
from pam_arm_analysis.sweeps.errors import OutputError, SpecError  # noqa: E402
from pam_arm_analysis.sweeps.sweep import (  # noqa: E402
    BATCH_METRICS,
    FACTORS,
    METRICS,
    chunk_ranges,
    sweep,
    tasks,
)
from pam_arm_analysis.sweeps.sweep_spec import parse, run_generator  # noqa: E402
from pam_arm_sim.model import Model, preset  # noqa: E402

#: 2 × 2 points × 3 draws of 0.4 s: every path of a sweep in well under a second of numerics.
SPEC = {
    "scenario": {"profile": "steps", "duration": 0.4, "settle": 0.1},
    "base": {"pam_arm_controller": {"law": "sta"},
             "pam_arm_reference": {"steps.times": [0.0, 0.2]}},
    "grid": {"pam_arm_controller:sta.gain": [1.0, 3.0],
             "pam_arm_sim:uncertainty": [0.0, 0.05]},
    "draws": 3, "spread": 0.05, "seed": 11,
}


def _run(tmp_path: Path, name: str, spec: dict = SPEC, **options) -> bytes:
    path = sweep(parse(spec), tmp_path / name, progress=False, **options)
    return path.read_bytes()


def _table(raw: bytes):
    return pq.read_table(pa.BufferReader(raw)).to_pydict()


# -- the same table whatever computes it ------------------------------------------------------

def test_the_table_is_the_same_bit_for_bit_across_workers_and_chunk_sizes(tmp_path):
    reference = _run(tmp_path, "one", workers=1, chunk_size=12)
    assert _run(tmp_path, "two", workers=2, chunk_size=5) == reference
    for size in (1, 4, 7):
        assert _run(tmp_path, f"chunks{size}", workers=1, chunk_size=size) == reference
    table = _table(reference)
    assert table["run"] == list(range(12))
    assert table["point"] == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    assert table["draw"] == [0, 1, 2] * 4
    assert table["pam_arm_controller:sta.gain"] == [1.0] * 6 + [3.0] * 6
    assert table["pam_arm_sim:uncertainty"] == ([0.0] * 3 + [0.05] * 3) * 2
    assert set(METRICS) >= {"rms_error", "max_error", "total_variation", "peak_delta_p",
                            "over_p0", "high_frequency_rms", "torque_total_variation"}
    assert set(METRICS + FACTORS) <= set(table)
    # Each draw is its own plant: no two runs share their factors.
    assert len({table["factor_1"][i] for i in range(12)}) == 12


def test_a_dask_local_cluster_gives_the_same_table(tmp_path):
    distributed = pytest.importorskip("distributed")
    reference = _run(tmp_path, "local", workers=1, chunk_size=4)
    # In-process workers (inproc transport, no sockets) keep the test light; the engine's path
    # (submit, as_completed, results back to the client that writes them) is the same.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert _run(tmp_path, "dask", client=client, chunk_size=5) == reference


def test_each_runs_generator_is_spawned_from_the_seed_by_its_global_index():
    children = np.random.SeedSequence(11).spawn(12)
    for g in (0, 5, 11):
        expected = np.random.default_rng(children[g]).uniform(-1.0, 1.0, 8)
        np.testing.assert_array_equal(run_generator(11, g).uniform(-1.0, 1.0, 8), expected)


def test_chunk_ranges_fill_the_gaps_left_by_chunks_done():
    assert chunk_ranges(10, 4, []) == [(0, 4), (4, 8), (8, 10)]
    assert chunk_ranges(10, 4, [(4, 7)]) == [(0, 4), (7, 10)]
    assert chunk_ranges(10, 3, [(0, 2), (2, 5), (9, 10)]) == [(5, 8), (8, 9)]
    assert chunk_ranges(5, 2, [(0, 5)]) == []


def test_a_chunk_is_cut_into_its_points_and_spread_over_idle_workers():
    spec = parse(SPEC)  # 4 points of 3 draws
    assert tasks(spec, [(0, 12)], 1) == [(0, 3), (3, 6), (6, 9), (9, 12)]
    assert tasks(spec, [(2, 8), (8, 10)], 2) == [(2, 3), (3, 6), (6, 8), (8, 9), (9, 10)]
    one = parse({**SPEC, "grid": {"pam_arm_controller:sta.gain": [1.0]}, "draws": 60})
    assert tasks(one, [(0, 60)], 1) == [(0, 60)]
    assert tasks(one, [(0, 60)], 2) == [(0, 30), (30, 60)]  # both workers work
    assert tasks(one, [(0, 60)], 3) == [(0, 15), (15, 30), (30, 60)]
    assert tasks(parse({**SPEC, "draws": 0, "spread": 0.0}), [(0, 4)], 8) == [
        (0, 1), (1, 2), (2, 3), (3, 4)]  # a run is not cut


def test_the_bar_moves_within_a_chunk_and_the_table_is_the_same(tmp_path):
    reference = _run(tmp_path, "one", workers=1, chunk_size=12)
    seen = []
    path = sweep(parse(SPEC), tmp_path / "bar", workers=1,
                 progress=lambda done, total: seen.append((done, total)))
    assert seen == [(3, 12), (6, 12), (9, 12), (12, 12)]  # one chunk of 256, point by point
    assert path.read_bytes() == reference
    one = {**SPEC, "grid": {"pam_arm_controller:sta.gain": [1.0]}, "draws": 6}
    assert _run(tmp_path, "spread", one, workers=2) == _run(tmp_path, "alone", one, workers=1)


def test_an_unreachable_scheduler_is_one_line_soon(tmp_path):
    import socket

    with socket.socket() as free:  # a port nothing listens on once closed
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(SPEC))
    output = tmp_path / "never"
    done = subprocess.run([sys.executable, "-m", "pam_arm.cli", "sweep", str(spec_file),
                           "--output", str(output), "--scheduler", f"tcp://127.0.0.1:{port}"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"error: --scheduler tcp://127.0.0.1:{port}: no Dask scheduler answered within 5 s")
    assert not output.exists()


def test_without_the_sweep_extra_one_line_says_which_to_install(tmp_path):
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(SPEC))
    output = tmp_path / "never"
    hide = "import sys; sys.modules['pyarrow'] = None; from pam_arm.cli import main; " \
           "sys.exit(main(sys.argv[1:]))"
    done = subprocess.run([sys.executable, "-c", hide, "sweep", str(spec_file), "--output",
                           str(output)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [
        "error: pam-arm sweep needs pyarrow, of the sweep extra: pip install 'pam-arm[sweep]'"]
    assert not output.exists()


# -- rows = direct simulate calls -------------------------------------------------------------

def _model_scaled(factors: np.ndarray) -> Model:
    nominal = preset("paper")
    return Model(positive=tuple(np.asarray(nominal.positive) * factors),
                 negative=tuple(np.asarray(nominal.negative) * factors), b=nominal.b,
                 r=nominal.r)


def test_each_row_is_what_simulate_gives_for_its_parameters_and_draw(tmp_path, monkeypatch):
    spec = parse(SPEC)
    table = _table(_run(tmp_path, "rows", workers=1, chunk_size=5))
    for run in (0, 4, 11):
        scenario = spec.scenario(table["point"][run])
        assert scenario.controller.sta_gain == table["pam_arm_controller:sta.gain"][run]
        factors = np.array([table[name][run] for name in FACTORS])
        expected = (1.0 + scenario.plant.uncertainty
                    + 0.05 * run_generator(11, run).uniform(-1.0, 1.0, 8))
        np.testing.assert_array_equal(factors, expected)
        # simulate() takes its true plant from PlantConfig.true_model: give it this draw's.
        monkeypatch.setattr(type(scenario.plant), "true_model",
                            lambda self, f=factors: _model_scaled(f))
        single = metrics.compute(simulate(scenario), settle=0.1)
        # The batch's traces are simulate's floats, and the metrics the same code on them.
        for name in METRICS:
            assert table[name][run] == getattr(single, name), name
        monkeypatch.undo()


def test_the_batch_metrics_alone_are_simulates_to_rounding_and_quicker(tmp_path):
    spec = {**SPEC, "metrics": "batch"}
    quick = _table(_run(tmp_path, "batch", spec, workers=1, chunk_size=5))
    full = _table(_run(tmp_path, "all", workers=1, chunk_size=5))
    assert set(full) - set(quick) == set(METRICS) - set(BATCH_METRICS) != set()
    for name in BATCH_METRICS:
        # The batch sums in its own order: the same figures to rounding.
        assert quick[name] == pytest.approx(full[name], rel=1e-12), name
    assert quick["factor_3"] == full["factor_3"]


def test_without_draws_each_point_is_one_run_at_the_plants_own_uncertainty(tmp_path):
    spec = {**SPEC, "draws": 0, "spread": 0.0,
            "grid": {"pam_arm_sim:uncertainty": [-0.1, 0.1], "pam_arm_sim:command_delay":
                     [0.0, 0.002]}}
    table = _table(_run(tmp_path, "nodraw", spec, workers=1))
    assert table["draw"] == [0, 0, 0, 0]
    parsed = parse(spec)
    for run in range(4):
        # The same loop as pam-arm simulate: the very floats.
        single = metrics.compute(simulate(parsed.scenario(run)), settle=0.1)
        for name in METRICS:
            assert table[name][run] == getattr(single, name), name
    assert len(set(table["rms_error"])) == 4  # the delay and the uncertainty do act


# -- resume -----------------------------------------------------------------------------------

def test_a_sweep_killed_mid_way_resumes_and_gives_the_uninterrupted_table(tmp_path):
    spec = {**SPEC, "scenario": {"profile": "sines", "duration": 2.0, "settle": 0.5},
            "grid": {"pam_arm_controller:sta.gain": [1.0, 2.0, 3.0, 4.0, 5.0]}, "draws": 12}
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(spec))
    output = tmp_path / "killed"
    chunks = output / "chunks"
    command = [sys.executable, "-m", "pam_arm.cli", "sweep", str(spec_file), "--output",
               str(output), "--workers", "1", "--chunk-size", "2"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60.0
        while len(list(chunks.glob("*.parquet"))) < 3:
            assert process.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline, "no chunk written in 60 s"
            time.sleep(0.02)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
    before = {p.name: p.stat().st_mtime_ns for p in chunks.glob("*.parquet")}
    assert 3 <= len(before) < 30 and not (output / "runs.parquet").exists()
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    # The chunks written before the kill are kept as they were, not computed again.
    assert {p: (chunks / p).stat().st_mtime_ns for p in before} == before
    assert (output / "runs.parquet").read_bytes() == _run(tmp_path, "whole", spec, workers=1)


def test_a_damaged_chunk_is_set_aside_and_computed_again(tmp_path):
    reference = _run(tmp_path, "out", workers=1, chunk_size=5)
    chunk = tmp_path / "out" / "chunks" / "000000005-000000010.parquet"
    chunk.write_bytes(chunk.read_bytes()[:100])  # what a machine that died may leave
    (tmp_path / "out" / "runs.parquet").unlink()
    assert _run(tmp_path, "out", workers=1, chunk_size=5) == reference
    assert chunk.with_suffix(".bad").exists() and chunk.exists()
    stored = pq.read_schema(tmp_path / "out" / "runs.parquet").metadata[b"pam_arm.sweep.spec"]
    assert yaml.safe_load(stored) == parse(SPEC).to_dict()


def test_an_output_of_another_spec_or_other_files_is_refused(tmp_path):
    _run(tmp_path, "out", workers=1)
    other = copy.deepcopy(SPEC)
    other["seed"] = 12
    with pytest.raises(OutputError, match="another spec"):
        _run(tmp_path, "out", other, workers=1)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not empty"):
        _run(tmp_path, "busy", workers=1)
    assert _run(tmp_path, "out", workers=2) == (tmp_path / "out" / "runs.parquet").read_bytes()


# -- spec errors ------------------------------------------------------------------------------

def _with(path: str, value):
    """SPEC with the key at ``path`` (dots between levels, a node:parameter key whole) set to
    ``value``, or removed for ``...``."""
    spec = copy.deepcopy(SPEC)
    *parents, last = path.split("/")
    where = spec
    for key in parents:
        where = where[key]
    if value is ...:
        del where[last]
    else:
        where[last] = value
    return spec


BAD_SPECS = [
    (_with("grid", {}), "grid: empty"),
    (_with("grid", ...), "grid: empty"),
    (_with("grid/pam_arm_plant:uncertainty", [0.1]),
     "grid: pam_arm_plant:uncertainty: unknown node"),
    (_with("grid/pam_arm_sim:stiffness", [0.1]), "grid: pam_arm_sim:stiffness: unknown parameter"),
    (_with("grid/sta.gain", [0.1]), "grid: sta.gain: write node:parameter"),
    (_with("grid/pam_arm_controller:sta.gain", [1.0, -2.0]),
     r"grid: pam_arm_controller:sta.gain\[1\]: sta.gain = -2.0: must be finite and >= 0"),
    (_with("grid/pam_arm_controller:sta.exponent", [0.9]),
     r"grid: pam_arm_controller:sta.exponent\[0\]"),
    (_with("grid/pam_arm_controller:model", ["pid"]), r"grid: pam_arm_controller:model\[0\]"),
    (_with("grid/pam_arm_sim:uncertainty", []),
     "grid: pam_arm_sim:uncertainty = .* non-empty list"),
    (_with("grid/pam_arm_sim:uncertainty", 0.1),
     "grid: pam_arm_sim:uncertainty = .* non-empty list"),
    (_with("grid/pam_arm_controller:law", ["csmc"]),
     "grid: pam_arm_controller:law: also set in base"),
    (_with("grid/pam_arm_sim:command_delay", [0.0015]), r"grid: pam_arm_sim:command_delay\[0\]"),
    (_with("base/pam_arm_controller/csmc.gain", "high"), "base.pam_arm_controller.csmc.gain"),
    (_with("base/pam_arm_controller/gain", 1.0), "base.pam_arm_controller.gain: unknown parameter"),
    (_with("base/pam_arm_arm", {}), "base.pam_arm_arm: unknown node"),
    (_with("scenario/profile", "ramp"), "scenario.profile"),
    (_with("scenario/duration", 0.0), "scenario.duration"),
    (_with("scenario/speed", 2.0), "scenario.speed: unknown key"),
    (_with("draws", -1), "draws"),
    (_with("draws", 2.5), "draws"),
    (_with("seed", -3), "seed"),
    (_with("seed", "lucky"), "seed"),
    (_with("spread", 0.7), "spread"),
    (_with("spread", -0.1), "spread"),
    ({**_with("draws", 0)}, "spread: .* draws nothing"),
    (_with("runs", 10), "runs: unknown key"),
    (_with("metrics", "some"), "metrics = 'some'"),
    # A rule between parameters, met by each value alone but not by a point of the product.
    ({**SPEC, "grid": {"pam_arm_sim:dt": [0.001, 0.002], "pam_arm_sim:command_delay": [0.003]}},
     r"grid point 1 \(pam_arm_sim:dt=0.002, pam_arm_sim:command_delay=0.003\)"),
    (_with("grid/pam_arm_sim:duration", [0.4, 0.0]), r"grid point 1 .*duration = 0.0"),
    (_with("scenario/settle", 0.4), r"grid point 0 .*scenario.settle = 0.4"),
    ([1, 2], "spec = \\[1, 2\\]: must be a mapping"),
    (_with("grid/pam_arm_sim:position_noise", [0.0, 1e-3]),
     r"grid: pam_arm_sim:position_noise\[1\]: sensor noise cannot be swept yet"),
    ({**SPEC, "base": {**SPEC["base"], "pam_arm_sim": {"velocity_noise": 0.01}}},
     "base.pam_arm_sim.velocity_noise: sensor noise"),
]


@pytest.mark.parametrize("raw,message", BAD_SPECS, ids=[m for _, m in BAD_SPECS])
def test_a_bad_spec_is_refused_naming_the_key(raw, message):
    with pytest.raises(SpecError, match=message):
        parse(raw)


@pytest.mark.parametrize("option", ["workers", "chunk_size", "dask_local"])
def test_a_bad_engine_option_is_refused_before_anything_runs(tmp_path, option):
    with pytest.raises(SpecError, match=f"--{option.replace('_', '-')} = 0"):
        sweep(parse(SPEC), tmp_path / "out", progress=False, **{option: 0})
    assert not (tmp_path / "out").exists()


def test_the_command_refuses_a_bad_spec_before_anything_runs(tmp_path):
    spec_file = tmp_path / "bad.yaml"
    spec_file.write_text(yaml.safe_dump(_with("grid/pam_arm_controller:sta.gain", [1.0, -2.0])))
    output = tmp_path / "never"
    done = subprocess.run([sys.executable, "-m", "pam_arm.cli", "sweep", str(spec_file),
                           "--output", str(output)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "pam_arm_controller:sta.gain[1]" in done.stderr and "Traceback" not in done.stderr
    assert not output.exists()


def test_every_parameter_simulate_takes_can_be_swept():
    from pam_arm_analysis.sweeps.sweep_spec import NODES
    from pam_arm_common.schema import specs

    for node, config_cls in NODES.items():
        for entry in specs(config_cls):
            key = f"{node}:{entry.name}"
            value = list(entry.default) if isinstance(entry.default, tuple) else entry.default
            value = 0.4 if entry.name == "duration" else value  # 0 = run on: not a sweep's
            spec = parse({**SPEC, "base": {}, "grid": {key: [value, value]}})
            assert spec.values(1)[key] == spec.grid[0][1][0] and spec.points == 2, key


# -- robustness maps --------------------------------------------------------------------------

def test_a_maps_cells_are_the_median_and_worst_of_direct_simulate_calls(tmp_path):
    from pam_arm_analysis.sweeps.sweep_map import compute_map, write_map

    # A third key (the law) is folded into each cell with the draws: worst over both.
    spec = {**SPEC, "base": {"pam_arm_reference": {"steps.times": [0.0, 0.2]}}, "draws": 0,
            "spread": 0.0,
            "grid": {"pam_arm_controller:law": ["csmc", "sta"],
                     "pam_arm_sim:uncertainty": [-0.2, 0.2],
                     "pam_arm_controller:surface_slope": [1.0, 4.0, 8.0]}}
    parsed = parse(spec)
    table = _table(_run(tmp_path, "map", spec, workers=1))
    m = compute_map(parsed, table, "pam_arm_controller:surface_slope", "pam_arm_sim:uncertainty",
                    "max_error")
    assert m.xs == (1.0, 4.0, 8.0) and m.ys == (-0.2, 0.2) and m.median.shape == (2, 3)
    direct = {}
    for point in range(parsed.points):
        v = parsed.values(point)
        single = metrics.compute(simulate(parsed.scenario(point)), settle=0.1).max_error
        key = (v["pam_arm_sim:uncertainty"], v["pam_arm_controller:surface_slope"])
        direct.setdefault(key, []).append(single)
    for i, u in enumerate(m.ys):
        for j, slope in enumerate(m.xs):
            cell = direct[(u, slope)]
            assert m.runs[i, j] == len(cell) == 2
            assert m.median[i, j] == pytest.approx(np.median(cell), rel=1e-12)
            assert m.worst[i, j] == pytest.approx(max(cell), rel=1e-12)
    assert len({round(x, 12) for x in m.worst.ravel()}) == 6  # the cells do differ
    png, csv_path = write_map(m, tmp_path / "maps")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = csv_path.read_text().splitlines()
    assert len(rows) == 7 and rows[1].startswith("1,-0.2,2,")
    assert float(rows[1].split(",")[4]) == m.worst[0, 0]


@pytest.mark.parametrize("x,y,metric,message", [
    ("pam_arm_controller:sta.gain", "pam_arm_controller:csmc.gain", "rms_error", "--map Y"),
    ("pam_arm_sim:uncertainty", "pam_arm_sim:uncertainty", "rms_error", "both"),
    ("pam_arm_controller:sta.gain", "pam_arm_sim:uncertainty", "happiness", "--map METRIC"),
])
def test_a_map_of_keys_the_grid_lacks_is_refused(x, y, metric, message):
    from pam_arm_analysis.sweeps.sweep_map import check_map

    with pytest.raises(SpecError, match=message):
        check_map(parse(SPEC), x, y, metric)


def test_the_command_draws_the_maps_asked_for(tmp_path):
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(SPEC))
    done = subprocess.run(
        [sys.executable, "-m", "pam_arm.cli", "sweep", str(spec_file), "--output",
         str(tmp_path / "out"), "--workers", "1", "--map", "pam_arm_sim:uncertainty",
         "pam_arm_controller:sta.gain", "total_variation"],
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    stem = "total_variation-pam_arm_sim.uncertainty-pam_arm_controller.sta.gain"
    assert {p.name for p in (tmp_path / "out" / "maps").iterdir()} == {f"{stem}.png",
                                                                       f"{stem}.csv"}
    refused = subprocess.run(
        [sys.executable, "-m", "pam_arm.cli", "sweep", str(spec_file), "--output",
         str(tmp_path / "other"), "--map", "pam_arm_sim:dt", "pam_arm_controller:sta.gain",
         "rms_error"], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "--map X" in refused.stderr
    assert not (tmp_path / "other").exists()
