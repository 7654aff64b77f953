"""The fmdp command line: exit codes, one-line errors, and the figures it prints."""

import re
import signal
import subprocess
import sys
import time

import pytest

import fmdp
from helpers import ROOT, run_fmdp

COFFEE = ROOT / "domains" / "coffee_robot" / "domain.toml"
STATE = "huc=no,hrc=yes,w=no,r=yes,u=no,l=office"
NEXT = "huc=yes,hrc=no,w=no,r=yes,u=no,l=office"


def assert_user_error(run, *fragments):
    assert run.returncode == 2, run
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_check_valid_file():
    run = run_fmdp("check", COFFEE)
    assert run.returncode == 0, run.stderr
    assert run.stdout.count("\n") == 1 and "ok" in run.stdout and "64 states" in run.stdout and "pgmpy models checked" in run.stdout


def test_check_missing_file():
    assert_user_error(run_fmdp("check", "nowhere/domain.toml"), "nowhere/domain.toml: file", "readable")


def test_info_lists_variables_parents_and_bytes():
    run = run_fmdp("info", "sysadmin", "--param", "n=3")
    assert run.returncode == 0, run.stderr
    out = run.stdout
    assert "3 variables, 8 states; 4 actions" in out
    assert "noop: c1' <- c1, c3; c2' <- c2, c1; c3' <- c3, c2" in out
    assert "6 unique for 12 (action, node) pairs" in out  # 3 running laws + 3 reboots, by hand
    assert "cpds[0]{i=1}: P(c1' | c1, c3)  8 entries, 64 B  [noop, reboot2, reboot3]" in out


def test_prob_prints_p_and_log_p():
    run = run_fmdp("prob", "coffee_robot", "--state", STATE, "--action", "delc", "--next", NEXT)
    assert run.returncode == 0, run.stderr
    expected = 0.75 * 0.9 * 0.63  # huc' (delivered), hrc' (handed over), r' (rain persists)
    p_line, logp_line = run.stdout.strip().splitlines()
    assert float(p_line.split("=")[1]) == pytest.approx(expected, abs=1e-15)
    assert logp_line.startswith("log P = ")


def test_prob_projected_on_features():
    run = run_fmdp("prob", COFFEE, "--state", STATE, "--action", "delc", "--next", NEXT, "--features", "huc,hrc")
    assert run.returncode == 0, run.stderr
    assert float(run.stdout.splitlines()[0].split("=")[-1]) == pytest.approx(0.75 * 0.9, abs=1e-15)


def test_prob_bad_state_value_names_the_near_state():
    assert_user_error(
        run_fmdp("prob", "coffee_robot", "--state", STATE.replace("office", "offce"), "--action", "delc", "--next", NEXT),
        "'offce'",
        "did you mean 'office'?",
    )


def test_prob_invalid_action():
    assert_user_error(run_fmdp("prob", "coffee_robot", "--state", STATE, "--action", "fly", "--next", NEXT), "action", "'fly'")


def test_unknown_domain_name():
    assert_user_error(run_fmdp("info", "sysadmn"), "did you mean 'sysadmin'?")


def test_bad_parameter_argument():
    assert_user_error(run_fmdp("info", "sysadmin", "--param", "n"), "NAME=VALUE")
    assert_user_error(run_fmdp("info", "sysadmin", "--param", "nn=3"), "did you mean 'n'?")


def test_unknown_command_and_benchmark():
    assert run_fmdp("frobnicate").returncode == 2
    assert_user_error(run_fmdp("bench", "kernal"), "did you mean 'kernel'?")


@pytest.mark.parametrize("where", ["missing parent", "a directory", "a file as the parent", "read-only folder"])
@pytest.mark.parametrize("command", [["export", "coffee_robot", "--format", "spudd"], ["render", "deictic_game", "--steps", "1"]])
def test_bad_out_paths_get_one_line(tmp_path, where, command):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro").chmod(0o500)
    target = {
        "missing parent": tmp_path / "no" / "such" / "x.out",
        "a directory": tmp_path,
        "a file as the parent": tmp_path / "afile" / "x.out",
        "read-only folder": tmp_path / "ro" / "x.out",
    }[where]
    try:
        run = run_fmdp(*command, "--out", target)
    finally:
        (tmp_path / "ro").chmod(0o700)
    if where == "read-only folder" and run.returncode == 0:  # root ignores permissions: the write must then succeed
        assert target.exists()
        return
    assert_user_error(run, "--out")


@pytest.mark.parametrize("where", ["a file", pytest.param("read-only parent", marks=pytest.mark.slow)])  # as root, the second runs it all
def test_bad_out_folder_for_a_reproduction(tmp_path, where):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro").chmod(0o500)
    target = tmp_path / "afile" if where == "a file" else tmp_path / "ro" / "new" / "deeper"
    try:
        run = run_fmdp("reproduce", "figure2", "--quick", "--out", target)
    finally:
        (tmp_path / "ro").chmod(0o700)
    if where == "read-only parent" and run.returncode == 0:  # running as root: permissions do not apply
        assert (target / "summary.json").exists()
        return
    assert_user_error(run, "--out")


def test_a_closed_pipe_is_not_a_traceback():
    """`fmdp info sysadmin --param n=120 | head -1`: the reader leaves long before the output (past a pipe's 64 KB) is written."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fmdp", "info", "sysadmin", "--param", "n=120"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT
    )
    proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert proc.returncode == 0 and err == "", err  # the reader had what it wanted: quiet, as `seq 1e9 | head -1`


def test_a_pipe_closed_after_the_last_write_is_quiet_too():
    run = subprocess.run(
        f"{sys.executable} -m fmdp export {ROOT / 'tests/data/spudd/ippc2011/game_of_life_inst_mdp__1.spudd'} | head -c 10",
        shell=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
        executable="/bin/bash",
    )
    assert run.stdout == "// exporte" and run.stderr == "", run.stderr


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_long_command_stops_on_a_signal_with_one_line(sig, code):
    """`fmdp solve` of a 2^20-state model takes minutes: a signal stops it within seconds, one line, no traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fmdp", "solve", "sysadmin", "--param", "n=20", "--horizon", "3"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    time.sleep(4)
    assert proc.poll() is None, "the solve should still be running"
    sent = time.time()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=15)
    finally:
        proc.kill()
    assert time.time() - sent < 15 and proc.returncode == code, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("interrupted") and "Traceback" not in err, err
    assert all(line.startswith("solve: ") for line in lines[:-1]), err  # the progress it had shown


def test_reproduce_and_bench_help_list_their_targets_a_line_each():
    reproduce = run_fmdp("reproduce", "--help")
    assert reproduce.returncode == 0 and re.search(r"^\s+figure2\s+Figure 2 of the paper", reproduce.stdout, re.M), reproduce.stdout
    bench = run_fmdp("bench", "--help")
    assert bench.returncode == 0
    for name in ("agents", "game", "kernel", "spudd", "weights"):
        assert re.search(rf"^\s+{name}\s+\S", bench.stdout, re.M), bench.stdout
    assert_user_error(run_fmdp("reproduce"), "the name of an experiment", "figure2")


def _undocumented(parser, where):
    """Arguments of ``parser`` and its sub-commands that have no help text."""
    import argparse

    missing = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                missing += _undocumented(sub, f"{where} {name}")
        elif not isinstance(action, argparse._HelpAction) and not (action.help or "").strip():
            missing.append(f"{where}: {'/'.join(action.option_strings) or action.dest}")
    return missing


def test_every_option_of_every_command_has_help():
    from domains.deictic_game.figure2 import _parser as figure2_parser
    from domains.deictic_game.instruction_kinds import _parser as instructions_parser
    from fmdp.cli.main import build_parser

    assert (
        _undocumented(build_parser(), "fmdp")
        + _undocumented(figure2_parser(), "fmdp reproduce figure2")
        + _undocumented(instructions_parser(), "fmdp reproduce instructions")
        == []
    )


def test_type_errors_name_kinds_in_words(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text(
        '[parameters]\nn = 3\n[[variables]]\nname = 1\nstates = ["a"]\n[[actions]]\nname = "go"\n[[cpds]]\nchild = "x"\nmechanism = "uniform"\n'
    )
    run = run_fmdp("check", path)
    assert run.returncode == 2 and "expected a string, found an integer 1" in run.stderr, run.stderr
    run = run_fmdp("info", "sysadmin", "--param", "n=2.5")
    assert_user_error(run, "an integer like the declared 10", "a number 2.5")


def test_prob_errors_name_the_flag_and_features_need_only_what_they_read(tmp_path):
    assert_user_error(
        run_fmdp("prob", "coffee_robot", "--state", STATE, "--action", "delc", "--next", "huc=yes"), "--next", "no value for hrc"
    )
    run = run_fmdp("prob", "coffee_robot", "--state", STATE, "--action", "delc", "--next", "huc=yes", "--features", "huc")
    assert run.returncode == 0 and float(run.stdout.splitlines()[0].split("=")[-1]) == pytest.approx(0.75, abs=1e-15), run.stderr
    assert_user_error(
        run_fmdp("prob", "coffee_robot", "--state", STATE, "--action", "delc", "--next", "huc=yes", "--features", "hux"),
        "--features",
        "did you mean 'huc'?",
    )
    # an intra-slice arc: lane' reads speed', so projecting on lane needs speed in --next too
    readme = (ROOT / "README.md").read_text()
    (tmp_path / "robot.toml").write_text(re.search(r"```toml\n(.*?)```", readme, re.S).group(1))
    robot = tmp_path / "robot.toml"
    assert_user_error(
        run_fmdp("prob", robot, "--state", "speed=slow,lane=mid", "--action", "go", "--next", "lane=right", "--features", "lane"),
        "--next",
        "no value for speed",
    )
    run = run_fmdp(
        "prob", robot, "--state", "speed=slow,lane=mid", "--action", "go", "--next", "lane=right,speed=fast", "--features", "lane"
    )
    assert run.returncode == 0 and float(run.stdout.splitlines()[0].split("=")[-1]) == pytest.approx(0.5, abs=1e-15), run.stderr


def test_explicit_options_win_over_the_quick_preset():
    from domains.deictic_game.figure2 import QUICK, _config, _parser

    runs, config = _config(_parser().parse_args(["--quick", "--episodes", "100"]))
    assert (runs, config.episodes, config.nlearn) == (QUICK["runs"], 100, QUICK["nlearn"])
    runs, config = _config(_parser().parse_args(["--quick", "--runs", "3", "--nlearn", "50"]))
    assert (runs, config.episodes, config.nlearn) == (3, QUICK["episodes"], 50)


# --- the command line behaves like the tools people know -----------------------------------------
def test_version_and_bare_fmdp():
    version = run_fmdp("--version")
    assert version.returncode == 0 and version.stdout.strip() == f"fmdp {fmdp.__version__}"
    bare = run_fmdp()
    assert bare.returncode == 2 and bare.stdout == "" and "Traceback" not in bare.stderr
    assert bare.stderr.startswith("usage: fmdp") and "a command is needed" in bare.stderr.splitlines()[-1]


@pytest.mark.parametrize(
    "args, suggestion",
    [
        (["solve", "sysadmin", "--hoizon", "3"], "did you mean '--horizon'?"),
        (["prob", "sysadmin", "--sate", "c1=up", "--action", "noop", "--next", "c1=up"], "did you mean '--state'?"),
        (["--mechansms", "x", "check", "sysadmin"], "did you mean '--mechanisms'?"),
        (["slove", "sysadmin"], "did you mean 'solve'?"),
        (["bench", "--quik", "kernel"], "did you mean '--quick'?"),
    ],
)
def test_a_mistyped_option_or_command_gets_a_did_you_mean(args, suggestion):
    assert_user_error(run_fmdp(*args), suggestion)


def test_a_variable_given_twice_in_state_is_refused():
    run = run_fmdp("prob", COFFEE, "--state", STATE + ",w=yes", "--action", "move", "--next", NEXT)
    assert_user_error(run, "--state: expected each variable once, found 'w' twice (w=no and w=yes)")


def _option_lines(help_text: str) -> list[str]:
    """Each option's entry in an argparse --help (its lines joined), but -h and --version."""
    entries, current = [], None
    for line in help_text.splitlines():
        if re.match(r"^  -", line):
            current = [line]
            entries.append(current)
        elif current is not None and line.startswith("      "):
            current.append(line)
        else:
            current = None
    return [" ".join(" ".join(e).split()) for e in entries if not e[0].lstrip().startswith(("-h,", "--version"))]


@pytest.mark.parametrize(
    "command",
    [
        [],
        ["check"],
        ["info"],
        ["prob"],
        ["solve"],
        ["export"],
        ["render"],
        ["bench"],
        ["learn"],
        ["sweep"],
        ["rddl", "table"],
        ["reproduce", "figure2"],
        ["reproduce", "instructions"],
    ],
)
def test_every_option_says_its_default_in_help(command):
    run = run_fmdp(*command, "--help")
    assert run.returncode == 0, run.stderr
    options = _option_lines(run.stdout)
    assert options and [o for o in options if "default" not in o] == [], run.stdout


def test_solve_prints_its_size_and_estimate_first_then_an_eta():
    run = run_fmdp("solve", ROOT / "tests/data/spudd/ippc2011/sysadmin_inst_mdp__1.spudd")
    assert run.returncode == 0, run.stderr
    lines = run.stderr.splitlines()
    assert re.match(
        r"solve: sysadmin_inst_mdp__1: 1,024 states x 11 actions, 40 backups \(flat\); estimated [\d.]+ (s|ms) \(set-up", lines[0]
    ), lines
    assert all(line.startswith("solve: ") and "elapsed" in line for line in lines[1:]), lines
    assert all(re.match(r"solve: (backups|building P|step \d+/40, .*, ETA )", line) for line in lines[1:]), lines


def test_the_solve_report_shows_stages_and_an_eta_once_past_a_second_at_most_a_line_a_second(capsys):
    """The report on a fake clock (a real solve's timing varies with the machine)."""
    from fmdp.cli.main import _SolveReport
    from fmdp.solve.exact import SolveCost

    now = [0.0]
    cost = SolveCost(states=1024, actions=11, method="flat", backups=40, bounded=True, setup_seconds=0.5, backup_seconds=0.1)
    report = _SolveReport(cost, clock=lambda: now[0])
    report.stage("building P")  # at 0 s: too early to show
    now[0] = 1.5
    report.stage("backups")  # past a second: every stage is shown
    for step in range(1, 41):
        now[0] = 1.5 + 0.1 * step
        report.progress(step, 40, 0.0)
    report.close()
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "solve: backups (1.5 s elapsed)", lines
    steps = lines[1:]
    assert len(steps) == 4, lines  # 4 s of backups, a line a second at most
    assert re.match(r"solve: step 10/40, 2\.5 s elapsed, ETA 3(\.0)? s", steps[0]), steps
