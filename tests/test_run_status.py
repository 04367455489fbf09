"""A run's status is a type (:mod:`guidedrl.experiments.status`): a kind and, for a run in
use or failed, its reason; its text is what users read and what ``status.json`` holds, the
same as every earlier release wrote, so old study outputs still read."""

import json
from pathlib import Path

import pytest

from guidedrl.errors import ConfigError
from guidedrl.experiments.status import DONE, FINISHED, Kind, RunStatus, failed, in_use
from guidedrl.experiments.study import read_status

ROOT = Path(__file__).resolve().parent.parent

TEXTS = [
    (DONE, "done"),
    (FINISHED, "skipped (finished)"),
    (in_use("study pid 12 on node-3"), "skipped (in use by study pid 12 on node-3)"),
    (failed("ValueError: diverged\nTraceback ..."), "failed: ValueError: diverged\nTraceback ..."),
]


@pytest.mark.parametrize(("status", "text"), TEXTS)
def test_a_status_reads_and_writes_the_text_of_earlier_releases(status, text):
    assert str(status) == status.to_json() == text
    assert RunStatus.from_json(text) == status
    assert status.headline == text.splitlines()[0]
    assert status.skipped == (status.kind in (Kind.FINISHED, Kind.IN_USE))


def test_a_status_carries_its_reason_and_holder():
    assert in_use("pid 7 on h").holder == "pid 7 on h" and DONE.holder is None
    assert failed("OSError: disk full").reason == "OSError: disk full"
    with pytest.raises(ValueError, match="no reason"):
        RunStatus(Kind.DONE, "why")
    with pytest.raises(TypeError):
        RunStatus("done")  # a kind, not its text
    for text in ["", "Done", "skipped", "refused: node x", "failed", 3]:
        with pytest.raises(ValueError, match="run status"):
            RunStatus.from_json(text)


def test_every_committed_status_file_still_reads():
    files = sorted((ROOT / "results").rglob("status.json"))
    assert files
    for file in files:
        status = read_status(file.parent)  # keys relative to the output (some were not)
        texts = list(json.loads(file.read_text()).values())
        assert [str(v) for v in status.values()] == texts, file


def test_a_status_file_entry_that_is_no_status_is_one_line(tmp_path):
    (tmp_path / "status.json").write_text(json.dumps({"a/seed0": "done", "a/seed1": "??"}))
    with pytest.raises(ConfigError, match=r"a/seed1: not a run status: '\?\?'"):
        read_status(tmp_path)
    assert read_status(tmp_path / "none") == {}
