"""The mistakes users make, at every ``pam-arm`` subcommand and every console script: each
ends with exit code 2, one ``error:`` line naming what was wrong, no traceback, and nothing
written. Each case runs as its own short process in a fresh working folder, many at once."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "bags" / "sample"

PAM_ARM = [sys.executable, "-m", "pam_arm.cli"]
SCRIPTS = {"pam-arm-sim": "pam_arm_sim.node", "pam-arm-controller": "pam_arm_control.node",
           "pam-arm-reference": "pam_arm_reference.node", "pam-arm-record": "pam_arm_bag.recorder",
           "pam-arm-replay": "pam_arm_bag.replay", "pam-arm-bridge": "pam_arm_live.bridge"}

#: A params file with a value the controller refuses (it fails to start) and a section for a
#: misspelt node (a warning).
BAD_PARAMS = """pam_arm_controller:
  ros__parameters:
    surface_slope: -1.0
pam_arm_controler:
  ros__parameters:
    law: sta
"""


def _script(name: str, *args: str) -> list[str]:
    return [sys.executable, "-m", SCRIPTS[name], *args]


def _pam(*args: str) -> list[str]:
    return [*PAM_ARM, *args]


#: (what, command, words the error line must hold). ``{bag}`` is a copy of the sample bag,
#: ``{bad}`` one whose metadata.yaml is not UTF-8; ``EXISTING`` is a folder, ``bad.yaml``
#: holds BAD_PARAMS, all in the working folder.
OFFLINE = [
    ("no subcommand", _pam(), "command"),
    ("unknown subcommand", _pam("frob"), "frob"),
    ("run: unknown law", _pam("run", "--law", "stta"), "stta"),
    ("run: unknown mode", _pam("run", "--mode", "fast"), "fast"),
    ("run: duration not a number", _pam("run", "--duration", "abc"), "abc"),
    ("run: relative namespace", _pam("run", "--namespace", "arm2"), "arm2"),
    ("run: namespace with a dash", _pam("run", "--namespace", "/arm-2"), "/arm-2"),
    ("run: namespace token starting with a digit", _pam("run", "--namespace", "/2arm"),
     "starts with a number"),
    ("run: namespace with //", _pam("run", "--namespace", "//arm"), "repeated"),
    ("run: namespace ending in /", _pam("run", "--namespace", "/arm/"), "end with"),
    ("run: record over an existing folder", _pam("run", "--record", "EXISTING"), "EXISTING"),
    ("run: misspelt node in --set", _pam("run", "-s", "pam_arm_controler:sta.gain=3"),
     "pam_arm_controler"),
    ("run: misspelt parameter in --set", _pam("run", "-s", "pam_arm_controller:sta.gian=3"),
     "sta.gain"),
    ("run: --set without a node", _pam("run", "-s", "sta.gain=3"), "sta.gain=3"),
    ("run: the recorder's parameter without --record",
     _pam("run", "-s", "pam_arm_recorder:depth=2"), "--record"),
    ("run: a duration of no step count", _pam("run", "--mode", "lockstep", "--duration", "1e308"),
     "duration"),
    ("run: a params file that is not there", _pam("run", "--params-file", "missing.yaml"),
     "missing.yaml"),
    ("run --processes: a node refuses the params file",
     _pam("run", "--processes", "--mode", "lockstep", "--duration", "0.01", "--params-file",
          "bad.yaml"), "surface_slope"),
    ("simulate: negative duration", _pam("simulate", "--duration", "-1"), "-1"),
    ("simulate: duration nan", _pam("simulate", "--duration", "nan"), "nan"),
    ("simulate: duration 0", _pam("simulate", "--duration", "0"), "duration"),
    ("simulate: shorter than settle", _pam("simulate", "--duration", "5"), "settle"),
    ("simulate: overflowing duration", _pam("simulate", "--duration", "1e308"), "duration"),
    ("simulate: overflowing delay", _pam("simulate", "-s", "pam_arm_sim:command_delay=1e308"),
     "command_delay"),
    ("simulate: misspelt parameter", _pam("simulate", "-s", "pam_arm_controller:sta.gian=3"),
     "sta.gian"),
    ("simulate: value out of range", _pam("simulate", "-s", "pam_arm_controller:sta.exponent=0.9"),
     "0.9"),
    ("simulate: unknown law", _pam("simulate", "-s", "pam_arm_controller:law=stta"), "stta"),
    ("simulate: unknown node", _pam("simulate", "-s", "foo:bar=3"), "foo"),
    ("simulate: a realtime mode offline", _pam("simulate", "--mode", "realtime"), "--mode"),
    ("report: missing bag", _pam("report", "MISSING"), "MISSING"),
    ("report: metadata.yaml not UTF-8", _pam("report", "{bad}", "--output", "out"),
     "metadata.yaml"),
    ("report: output is a file", _pam("report", "{bag}", "--output", "bad.yaml"),
     "bad.yaml exists and is not a folder"),
    ("paper: unknown study", _pam("paper", "--studies", "frob"), "frob"),
    ("paper: a bag not named as one of the paper's runs", _pam("paper", "{bag}"),
     "the paper's runs are named"),
    ("paper: missing bag", _pam("paper", "csmc_sines"), "csmc_sines"),
    ("bag info: missing bag", _pam("bag", "info", "MISSING"), "MISSING"),
    ("bag info: metadata.yaml not UTF-8", _pam("bag", "info", "{bad}"), "metadata.yaml"),
    ("bag: unknown action", _pam("bag", "frob", "{bag}"), "frob"),
    ("params: unknown scenario", _pam("params", "nope"), "nope"),
    ("demo: unknown option", _pam("demo", "--frob"), "--frob"),
    ("param: unknown action", _pam("param", "frob", "pam_arm_controller"), "frob"),
    ("param: no node", _pam("param", "get"), "node"),
    ("param set: no value", _pam("param", "set", "pam_arm_controller", "law"), "value"),
    ("lifecycle set: no transition", _pam("lifecycle", "set", "pam_arm_controller"),
     "transition"),
    ("status: listen not a number", _pam("status", "--listen", "abc"), "abc"),
    ("replay: missing bag", _pam("replay", "MISSING"), "MISSING"),
    ("replay: offset past the end", _pam("replay", "{bag}", "--start-offset", "30"),
     "--start-offset"),
    ("replay --live: missing bag", _pam("replay", "--live", "MISSING"), "MISSING"),
    ("replay --live: rate 0", _pam("replay", "--live", "{bag}", "--rate", "0"), "--rate"),
    ("sweep: missing spec", _pam("sweep", "missing.yaml", "-o", "out"), "missing.yaml"),
    ("tune: missing spec", _pam("tune", "missing.yaml", "-o", "out"), "missing.yaml"),
    ("pam-arm-sim: negative duration", _script("pam-arm-sim", "--ros-args", "-p", "duration:=-1"),
     "duration"),
    ("pam-arm-sim: overflowing delay",
     _script("pam-arm-sim", "--ros-args", "-p", "command_delay:=1e308"), "command_delay"),
    ("pam-arm-sim: unknown mode", _script("pam-arm-sim", "--ros-args", "-p", "mode:=fast"),
     "fast"),
    ("pam-arm-sim: params file not there",
     _script("pam-arm-sim", "--ros-args", "--params-file", "missing.yaml"), "params file"),
    ("pam-arm-controller: exponent out of range",
     _script("pam-arm-controller", "--ros-args", "-p", "sta.exponent:=0.9"), "sta.exponent"),
    ("pam-arm-controller: unknown law",
     _script("pam-arm-controller", "--ros-args", "-p", "law:=stta"), "law"),
    ("pam-arm-reference: unknown profile",
     _script("pam-arm-reference", "--ros-args", "-p", "profile:=ramp"), "ramp"),
    ("pam-arm-reference: overflowing frequency",
     _script("pam-arm-reference", "--ros-args", "-p", "sines.frequencies:=[1e300]"),
     "sines.frequencies"),
    ("pam-arm-record: over an existing folder",
     _script("pam-arm-record", "--ros-args", "-p", "output:=EXISTING"), "EXISTING"),
    ("pam-arm-record: depth 0", _script("pam-arm-record", "--ros-args", "-p", "depth:=0"),
     "depth"),
    ("pam-arm-replay: missing bag", _script("pam-arm-replay", "MISSING"), "MISSING"),
    ("pam-arm-controller: not a ROS argument after --ros-args",
     _script("pam-arm-controller", "--ros-args", "--bogus"), "--bogus"),
    ("pam-arm-replay: topic not in the bag",
     _script("pam-arm-replay", "{bag}", "--topics", "/nope"), "/nope"),
    ("pam-arm-replay: offset nan", _script("pam-arm-replay", "{bag}", "--start-offset", "nan"),
     "--start-offset"),
    ("pam-arm-replay: rate 0", _script("pam-arm-replay", "{bag}", "--rate", "0"), "--rate"),
    ("pam-arm-bridge: negative max_rate",
     _script("pam-arm-bridge", "--ros-args", "-p", "max_rate:=-1"), "max_rate"),
]

#: Mistakes at a running node (the controller of :func:`controller`).
ONLINE = [
    ("param get: misspelt name", _pam("param", "get", "pam_arm_controller", "sta.gian"),
     "sta.gain"),
    ("param describe: misspelt name",
     _pam("param", "describe", "pam_arm_controller", "sta.gian"), "sta.gian"),
    ("param set: misspelt name", _pam("param", "set", "pam_arm_controller", "sta.gian", "3"),
     "sta.gian"),
    ("param set: value out of range",
     _pam("param", "set", "pam_arm_controller", "sta.exponent", "0.9"), "sta.exponent"),
    ("param set: not a parameter value",
     _pam("param", "set", "pam_arm_controller", "law", "[1, sta]"), "law"),
    ("lifecycle set: a transition not offered",
     _pam("lifecycle", "set", "pam_arm_controller", "configure"), "configure"),
]


def _folder_state(folder: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``folder`` with its size and modification time."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*"))}


def _prepare(folder: Path) -> dict[str, str]:
    """The working folder of one case: the files the table names."""
    folder.mkdir(parents=True)
    (folder / "EXISTING").mkdir()
    (folder / "bad.yaml").write_text(BAD_PARAMS)
    shutil.copytree(SAMPLE, folder / "bag")
    shutil.copytree(SAMPLE, folder / "bad")
    with open(folder / "bad" / "metadata.yaml", "ab") as f:
        f.write(b"\xff\xfe not UTF-8\n")
    return {"bag": "bag", "bad": "bad"}


def _try(folder: Path, command: list[str]) -> tuple[subprocess.CompletedProcess, dict, dict]:
    names = _prepare(folder)
    before = _folder_state(folder)
    done = subprocess.run([a.format(**names) for a in command], cwd=folder, capture_output=True,
                          text=True, timeout=90, env={**os.environ, "PYTHONFAULTHANDLER": "1"})
    return done, before, _folder_state(folder)


def _run_all(base: Path, table: list) -> dict:
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {what: pool.submit(_try, base / f"case{i}", command)
                   for i, (what, command, _) in enumerate(table)}
        return {what: f.result() for what, f in futures.items()}


def _check(result, words: str) -> None:
    done, before, after = result
    shown = f"exit {done.returncode}\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    assert done.returncode == 2, shown
    errors = [line for line in (done.stdout + done.stderr).splitlines()
              if line.startswith("error:")]
    assert len(errors) == 1, shown
    assert words in errors[0], shown
    assert "Traceback" not in done.stderr and "Fatal Python error" not in done.stderr, shown
    assert after == before, shown


@pytest.fixture(scope="module")
def offline_results(tmp_path_factory):
    """Every case of :data:`OFFLINE`, run once, a few at a time."""
    return _run_all(tmp_path_factory.mktemp("offline"), OFFLINE)


@pytest.fixture(scope="module")
def controller(tmp_path_factory):
    """A controller node running in the tests' domain, its parameters answering."""
    log = tmp_path_factory.mktemp("controller") / "controller.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(_script("pam-arm-controller"), stdout=out, stderr=subprocess.STDOUT)
    try:
        up = subprocess.run(_pam("param", "get", "pam_arm_controller", "law", "--timeout", "30"),
                            capture_output=True, text=True, timeout=60)
        assert up.returncode == 0, (up.stderr, log.read_text())
        yield proc
    finally:
        from pam_arm.graph import stop_processes

        stop_processes([proc])


@pytest.fixture(scope="module")
def online_results(controller, tmp_path_factory):
    return _run_all(tmp_path_factory.mktemp("online"), ONLINE)


def test_the_table_covers_every_subcommand_and_console_script():
    from pam_arm.cli import parser

    table = OFFLINE + ONLINE
    assert len(table) >= 40
    assert {command[2] for _, command, _ in table} == {"pam_arm.cli", *SCRIPTS.values()}
    subcommands = {command[3] for _, command, _ in table if len(command) > 3
                   and command[2] == "pam_arm.cli"}
    assert subcommands >= set(parser()._subparsers._group_actions[0].choices)


@pytest.mark.subprocess
@pytest.mark.parametrize("what, words", [(w, words) for w, _, words in OFFLINE])
def test_a_mistake_is_one_error_line_and_exit_code_2(offline_results, what, words):
    _check(offline_results[what], words)


@pytest.mark.subprocess
@pytest.mark.parametrize("what, words", [(w, words) for w, _, words in ONLINE])
def test_a_mistake_at_a_running_node_is_one_error_line(online_results, what, words):
    _check(online_results[what], words)


@pytest.mark.subprocess
def test_param_dump_and_a_refused_value_keep_the_node_as_it_was(controller):
    dump = subprocess.run(_pam("param", "dump", "pam_arm_controller"), capture_output=True,
                          text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    assert "sta.exponent: 0.5" in dump.stdout and "law: csmc" in dump.stdout
    got = subprocess.run(_pam("param", "get", "pam_arm_controller", "sta.exponent"),
                         capture_output=True, text=True, timeout=60)
    assert got.stdout.strip() == "0.5"
