"""Atomic writes: a reader sees the old file or the new one, never a torn one."""

import pytest

from guidedrl.files import atomic_write


def test_atomic_write_replaces_the_file_on_success(tmp_path):
    target = tmp_path / "status.json"
    target.write_text("old")
    with atomic_write(target) as tmp:
        tmp.write_text("new")
        assert target.read_text() == "old"  # not yet: only on a clean exit
    assert target.read_text() == "new"
    assert list(tmp_path.iterdir()) == [target]


def test_atomic_write_keeps_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "policy.safetensors"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="killed mid-write"), atomic_write(target) as tmp:
        tmp.write_text("ha")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]  # no temporary file left behind


def test_atomic_write_leaves_no_file_when_a_first_write_fails(tmp_path):
    target = tmp_path / "progress.csv"
    with pytest.raises(OSError), atomic_write(target):
        raise OSError("disk full")
    assert not target.exists() and not list(tmp_path.iterdir())
