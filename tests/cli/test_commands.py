"""What the commands do besides refusing mistakes (tests/cli/test_mistakes.py): ``--help``
of the console scripts starts nothing, the launcher ends a run whose node fails to start
and lets the command line win over a params file, numbers are read as users write them,
offline metrics are strict JSON, a bag with an unreadable metadata.yaml can be reindexed,
and a closed pipe ends ``bag info`` quietly."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pam_arm import graph
from pam_arm.node_parameters import node_values, warn_unknown_sections
from pam_arm_common.param_text import load, parse, value_text

ROOT = Path(__file__).resolve().parents[2]
PAM_ARM = [sys.executable, "-m", "pam_arm.cli"]

#: Console script → (module, a parameter its help must list).
SCRIPTS = {"pam-arm-sim": ("pam_arm_sim.node", "command_delay (double"),
           "pam-arm-controller": ("pam_arm_control.node", "sta.exponent (double"),
           "pam-arm-reference": ("pam_arm_reference.node", "sines.frequencies (double[]"),
           "pam-arm-record": ("pam_arm_bag.recorder", "output"),
           "pam-arm-bridge": ("pam_arm_live.bridge", "max_rate (double"),
           "pam-arm-replay": ("pam_arm_bag.replay", "--start-offset")}


@pytest.mark.parametrize("flag", ["--help", "-h"])
@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_help_of_a_console_script_starts_nothing(tmp_path, script, flag):
    module, listed = SCRIPTS[script]
    done = subprocess.run([sys.executable, "-m", module, flag], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage:") and listed in done.stdout
    assert "[INFO]" not in done.stdout + done.stderr  # no node came to be
    assert list(tmp_path.iterdir()) == []  # no bag folder


def _python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_a_node_that_fails_to_start_ends_the_run_with_its_code():
    # The first node exits at once with 2, as a recorder refusing an existing bag does; the
    # "plant" would wait for ever. The launcher stops it and returns the node's code.
    cmds = [_python("import sys; sys.exit(2)"), _python("import time; time.sleep(120)")]
    assert graph.run_processes(cmds, timeout=60) == 2


def test_a_node_killed_from_outside_is_ridden_out():
    # A negative code (killed by a signal) is a fault the graph goes on through, as a
    # controller killed by hand: the run is the plant's.
    cmds = [_python("import os, signal; os.kill(os.getpid(), signal.SIGKILL)"),
            _python("import time; time.sleep(1.0)")]
    assert graph.run_processes(cmds, timeout=60) == 0


def test_the_command_line_wins_over_a_params_file_in_processes(tmp_path):
    file = tmp_path / "p.yaml"
    cmds = graph.commands({"pam_arm_controller": {"law": "csmc"}}, params_file=file)
    controller = next(c for c in cmds if c[2] == graph.NODES["pam_arm_controller"])
    # rcl takes the later of two values: the file first, then the -p of the options.
    assert controller.index("--params-file") < controller.index("law:=csmc")


def test_a_params_file_section_for_no_node_is_warned_about(tmp_path, capsys):
    file = tmp_path / "p.yaml"
    file.write_text(textwrap.dedent("""\
        pam_arm_controler: {ros__parameters: {law: sta}}
        /**: {ros__parameters: {use_sim_time: true}}
        /arm2/pam_arm_sim: {ros__parameters: {duration: 1.0}}
        """))
    warn_unknown_sections(file, ["pam_arm_sim", "pam_arm_controller"])
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "'pam_arm_controler'" in lines[0]


@pytest.mark.parametrize("text, value", [("1e308", 1e308), ("1.0e308", 1e308), ("2E-3", 2e-3),
                                         ("-1.5e+2", -150.0), ("3", 3), ("sta", "sta"),
                                         ("[1e3, 2]", [1000.0, 2]), (".inf", float("inf"))])
def test_numbers_are_read_as_users_write_them(text, value):
    assert parse(text) == value and type(parse(text)) is type(value)
    assert parse(value_text(parse(text))) == value  # and written back as they are read
    assert load(f"x: {text}\n") == {"x": value}


def test_set_reads_an_exponent_without_a_dot_as_a_number():
    assert node_values(["pam_arm_reference:sines.amplitude=1e308"]) == {
        "pam_arm_reference": {"sines.amplitude": 1e308}}


def test_simulate_prints_strict_json():
    done = subprocess.run([*PAM_ARM, "simulate", "--duration", "12"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr

    def refuse(constant):
        raise AssertionError(f"{constant} is not JSON")

    metrics = json.loads(done.stdout, parse_constant=refuse)
    assert metrics["duration"] == 12.0 and metrics["rms_error"] > 0
    # A figure that does not exist (the sines have no step to overshoot) is null, not NaN.
    assert all(step["overshoot"] is None for step in metrics["steps"])


def test_simulate_takes_the_paper_duration_of_the_profile():
    from pam_arm.cli import parser
    from pam_arm.commands import _offline_scenario

    for profile, duration in (("sines", 100.0), ("steps", 60.0)):
        args = parser().parse_args(["simulate", "--reference", profile])
        assert _offline_scenario(args).plant.duration == duration


def test_reindex_rewrites_a_metadata_yaml_that_is_not_utf8(tmp_path):
    bag = tmp_path / "bag"
    shutil.copytree(ROOT / "bags" / "sample", bag)
    with open(bag / "metadata.yaml", "ab") as f:
        f.write(b"\xff\xfe\n")
    done = subprocess.run([*PAM_ARM, "bag", "reindex", str(bag)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (bag / "metadata.yaml.orig").read_bytes().endswith(b"\xff\xfe\n")
    info = subprocess.run([*PAM_ARM, "bag", "info", str(bag)], capture_output=True, text=True,
                          timeout=60)
    assert info.returncode == 0 and "Messages:" in info.stdout, info.stderr


def test_bag_info_into_a_closed_pipe_ends_quietly():
    proc = subprocess.Popen([*PAM_ARM, "bag", "info", str(ROOT / "bags" / "sample")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything is written, as `| head -0`
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, err
    assert "Traceback" not in err


def test_an_exception_in_a_client_answer_does_not_crash_the_process():
    # rclpy 7.1.6's EventsExecutor dies of a segmentation fault when a task (a done callback)
    # raises; the client shows the error and ends with code 1 instead.
    code = textwrap.dedent("""\
        import sys
        from rclpy.task import Future
        from pam_arm.client_node import ClientNode
        from pam_arm_common.ros.process import run

        class Broken(ClientNode):
            def _ready(self):
                return True
            def _ask(self):
                answer = Future()
                self._then(answer, lambda value: [][value])
                answer.set_result(1)

        sys.exit(run(lambda context: [Broken("broken", "nobody", context=context)]))
        """)
    started = time.monotonic()
    done = subprocess.run(_python(code), capture_output=True, text=True, timeout=60)
    assert done.returncode == 1, done.stderr
    assert "IndexError" in done.stderr and "Segmentation fault" not in done.stderr
    assert time.monotonic() - started < 60
