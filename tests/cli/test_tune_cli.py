"""``pam-arm tune``: the command writes the five files and says what it chose; a bad spec or
a used output folder is refused with exit code 2, naming the key, before anything runs."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import pytest
import yaml

pytest.importorskip("pyarrow")
pytest.importorskip("scipy")

from pam_arm.cli import main  # noqa: E402

SPEC = {
    "scenario": {"profile": "steps", "duration": 0.3, "settle": 0.1},
    "base": {"pam_arm_controller": {"law": "csmc"}},
    "tune": {"pam_arm_controller:csmc.gain": [0.0, 4.0]},
    "draws": 2, "spread": 0.05,
    "optimizer": {"maxiter": 2, "popsize": 5},
}


def _spec_file(tmp_path, raw: dict):
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_the_command_writes_the_tuning_and_says_what_it_chose(tmp_path, capsys):
    output = tmp_path / "out"
    assert main(["tune", str(_spec_file(tmp_path, SPEC)), "-o", str(output),
                 "--workers", "1"]) == 0
    captured = capsys.readouterr()
    said = captured.out
    # The paper's gains, its two bounds checked, then 5 × (2 + 1) of the optimizer: the bar
    # counts the same 18 as the line.
    assert said.startswith("18 candidates (the paper's gains, 2 bounds checked, 15 of the "
                           "optimizer): csmc.gain = ") and "tune.md" in said
    assert "18/18" in captured.err
    assert sorted(p.name for p in output.iterdir()) == [
        "evaluations.parquet", "pareto.csv", "pareto.png", "tune.md", "tuned.yaml"]
    params = yaml.safe_load((output / "tuned.yaml").read_text())
    gain = params["pam_arm_controller"]["ros__parameters"]["csmc.gain"]
    assert 0.0 <= gain <= 4.0 and f"csmc.gain = {gain:.6g}" in said
    # A second run into the same folder is refused: a tuning does not overwrite.
    assert main(["tune", str(_spec_file(tmp_path, SPEC)), "-o", str(output)]) == 2
    assert "not an empty folder" in capsys.readouterr().err


def test_the_command_refuses_a_bad_spec_naming_the_key(tmp_path, capsys):
    raw = {**SPEC, "tune": {"pam_arm_controller:csmc.gain": [0.0, -4.0]}}
    output = tmp_path / "never"
    assert main(["tune", str(_spec_file(tmp_path, raw)), "-o", str(output)]) == 2
    err = capsys.readouterr().err
    assert "tune: pam_arm_controller:csmc.gain[1]: csmc.gain = -4.0" in err
    assert "Traceback" not in err and not output.exists()
    assert main(["tune", str(tmp_path / "missing.yaml"), "-o", str(output)]) == 2
    assert "spec: cannot read" in capsys.readouterr().err


def test_the_command_refuses_a_bad_worker_count_before_anything_runs(tmp_path, capsys):
    output = tmp_path / "never"
    assert main(["tune", str(_spec_file(tmp_path, SPEC)), "-o", str(output),
                 "--workers", "0"]) == 2
    assert "--workers = 0: must be an integer >= 1" in capsys.readouterr().err
    assert not output.exists()


def _bar_counts(stream):
    """Each ``done/total`` the progress bar draws on ``stream`` (tqdm: ``\\r``-separated)."""
    text = b""
    while chunk := stream.read1(256):
        text += chunk
        yield from (int(m.group(1)) for m in re.finditer(rb"\| *(\d+)/\d+ \[", chunk))


def test_ctrl_c_keeps_the_candidates_evaluated_and_the_best_of_them(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    # A budget of 5 × 201 candidates: far more than it reaches before the interrupt.
    raw = {**SPEC, "optimizer": {"maxiter": 200, "popsize": 5, "tol": 0.0}}
    output = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "pam_arm.cli", "tune", str(_spec_file(tmp_path, raw)), "-o",
         str(output), "--workers", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for done in _bar_counts(process.stderr):
            if done >= 5:  # the paper's gains, 2 bounds and 2 candidates of the optimizer
                process.send_signal(signal.SIGINT)
                break
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert b"interrupted: the candidates evaluated so far and the best of them are in" in err
    assert b"Traceback" not in err
    assert sorted(p.name for p in output.iterdir()) == [
        "evaluations.parquet", "pareto.csv", "pareto.png", "tune.md", "tuned.yaml"]
    rows = pq.read_table(output / "evaluations.parquet").to_pydict()
    assert 3 <= len(rows["evaluation"]) < 1 + 5 * 201
    assert rows["generation"][0] == -1 and rows["chosen"].count(True) == 1
    chosen = rows["chosen"].index(True)
    assert rows["cost"][chosen] == min(rows["cost"])  # never worse than the paper's (row 0)
    gain = yaml.safe_load((output / "tuned.yaml").read_text())[
        "pam_arm_controller"]["ros__parameters"]["csmc.gain"]
    assert gain == rows["pam_arm_controller:csmc.gain"][chosen]
    assert "interrupted in generation" in (output / "tune.md").read_text()


def test_without_the_sweep_extra_one_line_says_which_to_install(tmp_path):
    output = tmp_path / "never"
    hide = "import sys; sys.modules['scipy'] = None; from pam_arm.cli import main; " \
           "sys.exit(main(sys.argv[1:]))"
    done = subprocess.run([sys.executable, "-c", hide, "tune", str(_spec_file(tmp_path, SPEC)),
                           "-o", str(output)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [
        "error: pam-arm tune needs scipy, of the sweep extra: pip install 'pam-arm[sweep]'"]
    assert not output.exists()
