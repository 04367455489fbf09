"""The driving result set is a study (studies/driving-v2.toml) and ``guidedrl report
--driving`` tabulates it: the committed runs are that study's runs, its tables come back
from them digit for digit, its intervals are the textbook's, and bad input is one line."""

import json
from pathlib import Path

import pytest

from guidedrl.cli import main
from guidedrl.experiments.report.driving import (
    beside_row,
    learned_rows,
    markdown,
    pooled_lines,
    study_rows,
)
from guidedrl.experiments.report.statistics import wilson

ROOT = Path(__file__).resolve().parent.parent
STUDY_OUT = ROOT / "results" / "driving" / "v2" / "study"
TABLE = (ROOT / "results" / "driving" / "v2" / "table.md").read_text()


def test_wilson_interval_matches_the_textbook_values():
    # 4 crashes in 1,000 episodes: (0.156 %, 1.024 %), e.g. statsmodels' proportion_confint.
    lo, hi = wilson(4, 1000)
    assert (round(lo, 3), round(hi, 3)) == (0.156, 1.024)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 100.0
    lo, hi = wilson(500, 1000)
    assert lo < 50.0 < hi and hi - 50.0 == pytest.approx(50.0 - lo)
    with pytest.raises(ValueError, match="n must be positive"):
        wilson(0, 0)


def test_the_committed_runs_are_the_driving_studys_runs_and_all_finished():
    from guidedrl.experiments.study import check_finished_runs
    from guidedrl.experiments.study_file import load_study

    study = load_study(ROOT / "studies" / "driving-v2.toml", out=STUDY_OUT)
    check_finished_runs(study)  # each committed run is the same run as the study's
    assert (STUDY_OUT / "driving-v2.toml").read_text() == study.path.read_text()
    rows, _ = study_rows(STUDY_OUT)
    assert [(r.name, len(r.runs)) for r in rows[:5]] == [
        ("guided-sac-partial", 3),
        ("guided-sac-full", 3),
        ("sac-partial", 5),  # seeds 3-4 trained for issue 44
        ("sac-full", 3),
        ("asym-sac-partial", 3),
    ]
    # issue 26's result set (studies/imitation-gap.toml) follows, as far as it has run
    if (STUDY_OUT / "imitation-gap.toml").is_file():
        gap = load_study(ROOT / "studies" / "imitation-gap.toml", out=STUDY_OUT)
        check_finished_runs(gap)
        assert (STUDY_OUT / "imitation-gap.toml").read_text() == gap.path.read_text()
        names = [r.name for r in rows[5:]]
        assert names[:3] == [
            "guided-no-imitation-partial",
            "guided-tgrl-partial",
            "guided-tgrl-full",
        ]
        assert all(len(r.runs) <= 3 for r in rows[5:8])
        # issue 44's baselines (studies/privileged-targets.toml), as far as they have run
        if (STUDY_OUT / "privileged-targets.toml").is_file():
            targets = load_study(ROOT / "studies" / "privileged-targets.toml", out=STUDY_OUT)
            check_finished_runs(targets)
            assert set(names[3:]) <= {"sac-h4-partial"}
        else:
            assert len(names) == 3
    else:
        assert len(rows) == 5


def test_the_learned_rows_and_pooled_crashes_come_back_digit_for_digit():
    """From the committed runs' cached evaluations (driving-eval/), as the table says."""
    from guidedrl.envs.driving import fixed_scenarios

    rows, _ = study_rows(STUDY_OUT)
    rows = [r for r in rows if r.runs]  # a row not run yet is a blank line of the table
    fixed = fixed_scenarios(1000, 0)
    for line in markdown(learned_rows(rows, fixed, "summary"))[2:]:
        assert line in TABLE, line
    for line in pooled_lines(rows, fixed)[2:]:
        assert line in TABLE, line


def test_a_small_driving_study_is_reported_with_its_rows(tmp_path, capsys):
    study = tmp_path / "tiny.toml"
    study.write_text(
        'env = { "guidedrl/PedestrianCrossing-PO-v2" = "partial" }\n'
        f'seeds = 1\nbudget = 300\nout = "{tmp_path / "out"}"\n'
        "[eval]\nevery = 300\nepisodes = 1\n"
        "[defaults]\nstart-steps = 100\nupdate-after = 100\nhidden-sizes = [16]\n"
        '[algorithms.sac]\nalgo = "sac"\n'
    )
    assert main(["study", str(study), "--workers", "1"]) == 0
    assert "guidedrl report --driving" in capsys.readouterr().out
    report = tmp_path / "report"
    args = ["report", "--driving", str(tmp_path / "out"), "--out", str(report)]
    assert main([*args, "--scenarios", "5"]) == 0
    text = (report / "table.md").read_text()
    assert "| sac-partial | partial | 1 |" in text and "5 fixed test scenarios" in text
    assert (report / "collision_course.csv").read_text().count("sac-partial") == 1
    for png in ("curves.png", "crashes.png"):
        assert (report / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (report / "crashes.csv").read_text().count("sac-partial") == 2  # both sets
    assert "`crashes.png` draws each learner's crash %" in text
    cached = tmp_path / "out" / "guidedrl-PedestrianCrossing-PO-v2-partial" / "sac" / "seed0"
    assert (cached / "driving-eval" / "summary.json").is_file()
    assert "second test set" not in text  # only when asked: it costs N episodes a run
    assert main([*args, "--scenarios", "5", "--second-test", "7"]) == 0
    text = (report / "table.md").read_text()
    assert "## The second test set (7 scenarios of seed 44)" in text
    assert "| sac-partial | 1 | 7 |" in text
    saved = json.loads((cached / "driving-eval" / "second-test.json").read_text())
    assert (saved["scenarios"], saved["seed"]) == (7, 44)

    # A second study into the same OUT adds its rows after the first's (its runs not
    # trained yet), and a run directory given after OUT is a row of its own beside them.
    (tmp_path / "out" / "zz-second.toml").write_text(
        study.read_text()
        .replace("seeds = 1", "seeds = [4, 5]")
        .replace('[algorithms.sac]\nalgo = "sac"', '[algorithms.td3]\nalgo = "td3"')
    )
    beside = ["report", "--driving", str(tmp_path / "out"), str(cached), "--out", str(report)]
    assert main([*beside, "--scenarios", "5"]) == 0
    text = (report / "table.md").read_text()
    rows = (report / "table.csv").read_text().splitlines()
    names = [row.split(",")[0] for row in rows if ",partial," in row]
    assert names[-4:-1] == ["sac-partial", "td3-partial", f"sac-partial ({cached})"]
    assert "seeds 0 (tiny.toml), 4–5 (zz-second.toml)" in text
    assert "The last learned row of each table: one run each" in text
    assert f"| sac-partial ({cached}) | 1 | 5 |" in text  # its own pooled line
    assert "| td3-partial | partial | 0 | not run yet |" in text


def test_two_study_files_cannot_both_define_a_row(tmp_path):
    from guidedrl.errors import GuidedRLError

    body = 'env = { "guidedrl/PedestrianCrossing-PO-v2" = "partial" }\nseeds = 1\nbudget = 300\n'
    (tmp_path / "a.toml").write_text(body + '[algorithms.sac]\nalgo = "sac"\n')
    (tmp_path / "b.toml").write_text(body + '[algorithms.sac]\nalgo = "sac"\nhistory = 2\n')
    with pytest.raises(GuidedRLError, match=r"b.toml: algorithm 'sac' \(partial\) is also in"):
        study_rows(tmp_path)


def test_a_run_beside_the_study_is_named_after_its_directory():
    pilot = ROOT / "results" / "driving" / "v2" / "pilot"
    run = pilot / "guidedrl-PedestrianCrossing-PO-v2-partial" / "tgrl" / "seed0"
    row = beside_row(run)
    assert (row.name, row.observability, row.runs) == (f"tgrl-partial ({run})", "partial", [run])
    assert row.env_id == "guidedrl/PedestrianCrossing-PO-v2"
    assert row.label == "tgrl-partial seed0, beside"  # its name in curves.png's legend


def test_a_beside_dir_that_is_not_a_finished_run_is_one_line(tmp_path, capsys):
    code = main(["report", "--driving", str(STUDY_OUT), str(tmp_path), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code != 0 and f"{tmp_path} is not a finished run directory" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "args,named",
    [
        (["--scenarios", "0"], "--scenarios"),
        (["--out", "elsewhere"], "not the output of a study"),
    ],
)
def test_bad_driving_report_input_is_one_line(tmp_path, capsys, args, named):
    code = main(["report", "--driving", str(tmp_path), *args])
    err = capsys.readouterr().err
    assert code != 0 and named in err and "Traceback" not in err
