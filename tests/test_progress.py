"""The one progress reporter (sims.progress) and the drivers' report callback into it."""

from sims.pareto.job import progress_report
from sims.progress import Progress


def test_counts_and_stays_quiet_off_a_terminal(capsys):
    p = Progress(100, "test", enabled=True)
    report = progress_report(p)
    for it in range(3):
        report("nsga2 generation", it, 2, 16)
    p.note("a note")
    p.close()
    assert p.done == 48
    err = capsys.readouterr().err
    assert err.strip() == "a note"  # no bar on a non-terminal stderr, notes only


def test_disabled_says_nothing(capsys):
    with Progress(10, "test", enabled=False) as p:
        p.update(5)
        p.note("hidden")
    assert p.done == 5 and capsys.readouterr().err == ""
