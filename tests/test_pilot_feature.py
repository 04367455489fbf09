"""A pilot is a study feature: a study file's [pilot] table names the rule, the
validation scenarios and the baselines; ``guidedrl study FILE --score`` scores the
finished runs beside them and writes the verdict; the verdict follows the rule by value;
the reported test set and a missing rule are refused."""

import textwrap
from pathlib import Path

import pytest

from guidedrl.errors import ConfigError
from guidedrl.experiments.pilot import Entry, PilotSpec, pilot_spec, verdict


def entry(name, crash, success=99.0, timeouts=0.5, slow=1.0, ret=20.0, baseline=False):
    summary = {"crash_pct": crash, "success_pct": success, "timeout_pct": timeouts,
               "mean_discounted_return": ret}  # fmt: skip
    return Entry(name, Path(name), baseline, summary, {"slowdown_kmh": slow})


def test_the_verdict_follows_the_rule():
    spec = PilotSpec(rule=Path("RULE.md"), scenarios=1000)
    entries = [
        entry("sac", 0.5, baseline=True),
        entry("tgrl", 0.8, baseline=True),
        entry("a", 0.3),  # fewer crashes: beats the bar
        entry("b", 0.3, slow=3.0),  # as few crashes, slows more near gaps: first
        entry("c", 0.2, success=98.2),  # fewest crashes, but success 0.8 below the bar's
        entry("d", 0.1, success=97.0),  # not eligible
        entry("e", 0.4, timeouts=2.5),  # not eligible
    ]
    v = verdict(spec, entries)
    assert v["order"] == ["c", "b", "a", "sac", "tgrl"]
    assert v["bar"] == "sac"
    assert v["beats"] == ["b", "a"]
    assert verdict(spec, entries[2:])["bar"] is None  # no baseline: nothing to beat


def test_the_reported_test_set_and_unknown_keys_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="scenario-seed 0 is the reported test set"):
        PilotSpec(rule=Path("x"), scenario_seed=0)
    f = tmp_path / "s.toml"
    f.write_text('[pilot]\nrule = "R.md"\nscenario = 5\n')
    with pytest.raises(ConfigError, match="unknown \\[pilot\\] key 'scenario'"):
        pilot_spec(f)


STUDY = """\
name = "p"
env = {{ "guidedrl/PedestrianCrossing-PO-v2" = "partial" }}
seeds = [0]
budget = 300
out = "{out}"

[eval]
every = 300
episodes = 1

[defaults]
start-steps = 100
update-after = 100
hidden-sizes = [16]
tensorboard = false

[algorithms.arm]
algo = "sac"
history = 2

[pilot]
rule = "{rule}"
scenarios = 20
scenario-seed = 1

[pilot.baselines]
base = "{base}"
"""


from conftest import guidedrl_cli as guidedrl  # noqa: E402


def test_score_writes_the_pilot_table_beside_its_baselines(tmp_path):
    from conftest import small_config

    from guidedrl.training import train

    base = train(small_config(tmp_path / "base", env="guidedrl/PedestrianCrossing-PO-v2"))
    rule = tmp_path / "RULE.md"
    study = tmp_path / "pilot.toml"
    study.write_text(STUDY.format(out=tmp_path / "out", rule=rule, base=base))
    r = guidedrl("study", str(study), "--score", cwd=tmp_path)
    assert r.returncode == 2 and "write the rule before" in r.stderr, r.stderr
    rule.write_text("the rule\n")
    r = guidedrl("study", str(study), "--score", cwd=tmp_path)  # the arm has not run
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "out" / "pilot.md").read_text()
    assert "| base | baseline |" in text and "Not finished, not scored: arm" in text
    assert "**Provisional**" in text
    assert guidedrl("study", str(study), "--workers", "1", cwd=tmp_path).returncode == 0
    r = guidedrl("study", str(study), "--score", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "out" / "pilot.md").read_text()
    assert "| arm | arm |" in text and "Provisional" not in text
    assert "fixed_scenarios(20, seed=1)" in text and str(rule) in text
    assert (Path(base) / "driving-eval" / "validation.json").is_file()  # cached
    header = (tmp_path / "out" / "pilot.csv").read_text().splitlines()[0]
    assert header.startswith("entry,kind,run,crashes,crash_pct")


def test_score_needs_a_pilot_table(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent(STUDY.split("[pilot]")[0]).format(out=tmp_path / "o"))
    r = guidedrl("study", str(f), "--score", cwd=tmp_path)
    assert r.returncode == 2 and "--score needs a [pilot] table" in r.stderr, r.stderr


@pytest.mark.parametrize(
    "study_file", ["studies/imitation-gap-pilot.toml", "studies/imitation-pilot.toml"]
)
def test_a_committed_pilot_table_is_what_score_writes_from_its_runs(
    tmp_path, monkeypatch, study_file
):
    """Issue 26's two stages (driving validation, then MuJoCo final returns), once a
    script, are study files: ``--score`` writes from the committed runs exactly the
    committed pilot.md (the driving scores from each run's cached validation.json)."""
    import dataclasses

    from guidedrl.experiments.pilot import score_pilot
    from guidedrl.experiments.study_file import load_study

    root = Path(__file__).resolve().parent.parent
    monkeypatch.chdir(root)  # the [pilot] table's paths are the repository's
    study = load_study(study_file)
    spec = pilot_spec(study_file)
    written = score_pilot(dataclasses.replace(study, out=tmp_path), spec, log=lambda *_: None)
    assert written.read_text() == (study.out / "pilot.md").read_text()


def test_the_non_privileged_bar_is_the_stricter_one():
    """Issue 44's MuJoCo bar leaves out every row that reads the state (asymmetric SAC
    set issue 26's Walker2d bar; SAC sets this one)."""
    from guidedrl.experiments.pilot import mujoco_verdict
    from guidedrl.experiments.study_file import load_study

    root = Path(__file__).resolve().parent.parent
    study = load_study(root / "studies" / "imitation-pilot.toml")
    spec = pilot_spec(root / "studies" / "imitation-pilot.toml")
    spec = PilotSpec(**{**spec.__dict__, "bar_table": root / spec.bar_table})
    walker = next(r for r in mujoco_verdict(study, spec)[0] if r[1] == "Walker2d")
    assert walker[5] == "asym-sac"
    strict = PilotSpec(**{**spec.__dict__, "bar": "non-privileged"})
    walker = next(r for r in mujoco_verdict(study, strict)[0] if r[1] == "Walker2d")
    assert walker[5] == "sac"  # asymmetric SAC reads the state: it cannot set this bar


def test_a_mujoco_pilot_with_bases_passes_only_its_arms(tmp_path):
    """``[pilot.bases]`` says which rows are arms: a base (or a student's teacher) that
    clears the bar is no arm that passes; the table names each row's role."""
    import dataclasses

    from guidedrl.experiments.pilot import mujoco_verdict, score_mujoco
    from guidedrl.experiments.study_file import load_study

    root = Path(__file__).resolve().parent.parent
    study = load_study(root / "studies" / "privileged-targets-mujoco.toml")
    study = dataclasses.replace(
        study, out=tmp_path, runs=tuple(dataclasses.replace(r, config=dataclasses.replace(
            r.config, out=str(root / r.config.run_dir))) for r in study.runs),
    )  # fmt: skip
    loose = PilotSpec(rule=Path("RULE.md"), kind="mujoco", bar_table=root /
                      "results/pomdp/report/table.csv", ratio=0.1)  # fmt: skip
    # committed: belief-asym 636 / 952 and asym-sac 910 / 811 against 4258 / 540
    assert {"belief-asym", "asym-sac"} <= set(mujoco_verdict(study, loose)[1])
    spec = dataclasses.replace(loose, bases={"belief-asym": "asym-sac"})
    assert mujoco_verdict(study, spec)[1] == ["belief-asym"]
    text = score_mujoco(study, spec).read_text()
    assert "| asym-sac (base of belief-asym) | HalfCheetah |" in text
    assert "| belief-sac-h4 (not an arm) | HalfCheetah |" in text
    assert "- Pass: belief-asym" in text


def test_pilot_bases_must_name_rows_of_the_study(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[algorithms.arm]\nalgo = "sac"\n[pilot]\nrule = "R.md"\nkind = "mujoco"\n'
                 'bar-table = "t.csv"\n[pilot.bases]\narm = "bsae"\n')  # fmt: skip
    with pytest.raises(ConfigError, match=r"\[pilot.bases\] names 'bsae', not a row of the study"):
        pilot_spec(f)
    with pytest.raises(ConfigError, match=r"\[pilot.bases\] is for kind mujoco"):
        PilotSpec(rule=Path("R.md"), bases={"arm": "base"})  # a driving pilot's
