"""A committed results directory and the study files that made it are one recipe: every
run the directory holds is one a file names, with the config it trained with, and a
complete file's every run is there; so ``guidedrl study FILE`` skips every committed run
(and resumes what is missing) and the file, not a shell script, says how the directory
came to be."""

import dataclasses
from pathlib import Path

import pytest

from guidedrl.experiments.one_run import config_differences
from guidedrl.experiments.study_file import load_study

ROOT = Path(__file__).resolve().parents[1]
# results directory: {study file: complete (every run it names is committed)}; a tuple
# of patterns: complete but for the runs that match them (new seeds being trained)
RECIPES = {
    "results/pomdp": {
        "studies/pomdp.toml": (  # issue 44 item 5: the 0.5.0 refresh's new seeds
            "*-partial/td3/seed[34]",
            "Hopper-partial/sac-h4/seed[34]",
            "Swimmer-partial/sac-h4/seed[34]",
            "*-partial/recurrent-sac/seed[34]",
        ),
        "studies/pomdp-normalisation.toml": False,  # issue 44: training
    },
    "results/pomdp/pilots/imitation": {"studies/imitation-pilot.toml": True},
    "results/pomdp/pilots/temperature": {"studies/temperature.toml": True},
    "results/pomdp-1m": {"studies/pomdp-1m.toml": False},  # issue 41: training
    "results/driving/v2/pilot": {"studies/imitation-gap-pilot.toml": True},
    "results/privileged-targets/pilot": {"studies/privileged-targets-pilot.toml": False},
    "results/privileged-targets/mujoco": {"studies/privileged-targets-mujoco.toml": False},
    "results/privileged-targets/teacher": {"studies/privileged-targets-teacher.toml": True},
    "results/driving/v2/study": {
        "studies/driving-v2.toml": True,
        "studies/imitation-gap.toml": True,
        "studies/privileged-targets.toml": True,
    },
}


@pytest.mark.parametrize("results", sorted(RECIPES))
def test_the_study_files_are_their_results_directory(results, monkeypatch):
    monkeypatch.chdir(ROOT)  # a study file's out and publish are the repository's
    out = (ROOT / results).resolve()
    wanted, complete = {}, set()
    for study_file, is_complete in RECIPES[results].items():
        study = load_study(ROOT / study_file)
        results_dir = study.publish or study.out  # where its finished runs are committed
        assert results_dir == out, f"{study_file} writes to {results_dir}"
        runs = {Path(r.config.run_dir).relative_to(study.out): r for r in study.runs}
        wanted |= runs
        if isinstance(is_complete, tuple):  # complete but for these
            complete |= {d for d in runs if not any(d.match(p) for p in is_complete)}
        elif is_complete:
            complete |= set(runs)
    held = {p.parent.relative_to(out) for p in out.glob("*-*/*/seed*/policy.safetensors")}
    assert sorted(map(str, held - set(wanted))) == [], "committed runs no file names"
    assert sorted(map(str, complete - held)) == [], "runs a complete file names, not committed"
    differ = {
        str(d): c
        for d, r in wanted.items()
        if d in held and (c := config_differences(dataclasses.replace(r.config, out=str(out / d))))
    }
    assert differ == {}
