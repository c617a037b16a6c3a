"""The fpid command line: every subcommand documents itself; bad input fails cleanly."""

import json
import subprocess
import sys

import pytest

from sims.cli import build_parser, main


@pytest.fixture(autouse=True)
def _keep_device_count(monkeypatch):
    """``main`` asks XLA for one device per core; inside the test process that would change
    the device count of every later test, so it is a no-op here."""
    monkeypatch.setattr("fpid_jax.parallel.use_all_cpu_cores", lambda n=None: 1)


SUBCOMMANDS = ["surfaces", "fly", "paper", "pareto", "tune", "sweep", "bench"]
# Every command line with a help of its own: the commands, the sweep's plot and the
# benchmarks a user runs.
HELPS = [[c] for c in SUBCOMMANDS] + [["sweep", "plot"], ["bench", "sim"], ["bench", "gradient"]]
# What a plain install lacks: the test extra's packages (a help must not need them).
_PLAIN = (
    "import sys\nfor m in ('pytest', 'hypothesis', 'pymoo', 'importlinter'):\n"
    "    sys.modules[m] = None\n"
)


def test_every_help_exits_0_on_a_plain_install():
    """``--help`` and ``-h`` of every command and subcommand print its usage and exit 0,
    with the test extra's packages unimportable (one subprocess for all of them)."""
    code = _PLAIN + (
        "from sims.cli import main\n"
        f"for argv in {HELPS!r}:\n"
        "    for flag in ('--help', '-h'):\n"
        "        try:\n"
        "            rc = main([*argv, flag])\n"
        "        except SystemExit as e:\n"
        "            rc = e.code\n"
        "        assert rc in (0, None), (argv, flag, rc)\n"
        "        print('HELP-OK', ' '.join(argv))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.count("HELP-OK") == 2 * len(HELPS)
    assert "usage: fpid sweep plot" in proc.stdout and "usage: fpid bench sim" in proc.stdout


@pytest.mark.parametrize("cmd", ["surfaces", "fly", "paper", "pareto", "tune"])
def test_help_says_what_it_writes(cmd, capsys):
    with pytest.raises(SystemExit) as exc:
        main([cmd, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--out" in text and ("Writes" in text or "writes" in text)
    assert "the output:" in text  # grouped by section


def test_parser_lists_subcommands():
    text = build_parser().format_help()
    for cmd in SUBCOMMANDS:
        assert cmd in text


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["surfaces", "--alphas", "0,0.5"], "alpha=0.0"),
        (["surfaces", "--alphas", "a,b"], "comma-separated"),
        (["fly", "--set", "alpha_p=1.5"], "alpha_p"),
        (["fly", "--set", "k_p=nan"], "k_p"),
        (["fly", "--waypoints", "/nonexistent/wp.csv"], "not found"),
    ],
)
def test_bad_input_is_one_clear_line(argv, needle):
    proc = subprocess.run(
        [sys.executable, "-m", "sims", *argv], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert needle in err[-1]
    assert "Traceback" not in proc.stderr


def test_surfaces_writes_figures(tmp_path):
    assert main(["surfaces", "--alphas", "0.3,0.7", "--out", str(tmp_path)]) == 0
    for name in ("fig5_control_curves.png", "fig6_control_surfaces.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_fly_warns_when_the_flight_is_not_ok(tmp_path, capsys):
    """A valid controller that loses the vehicle still writes its plots and metrics (they
    show what happened), exits 0, and says on stderr that the flight is not ok."""
    # On the paper's Fig. 2 chain (no bridge bounding the output) this PID loses the vehicle.
    argv = ["fly", "--controller", "pid", "--set", "k_p=10,k_i=10,k_d=0", "--seconds", "20"]
    argv += ["--wind", "none", "--calibration", "none", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert "warning: the flight diverged" in capsys.readouterr().err
    record = json.loads((tmp_path / "metrics.json").read_text())
    assert record["status"] == "diverged" and record["rmse_m"] is None  # inf: strict JSON null
