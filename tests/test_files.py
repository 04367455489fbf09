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


def test_save_safetensors_writes_the_same_bytes_for_the_same_input(tmp_path):
    """The safetensors library orders its header's metadata differently from one call to
    the next; save_safetensors does not: a file is a function of its tensors and metadata
    (so two runs with the same seed write the same SHA-256), and reads back unchanged."""
    import json

    import numpy as np
    from safetensors import safe_open

    from guidedrl.files import save_safetensors

    rng = np.random.default_rng(0)
    tensors = {f"t{i}": rng.standard_normal((i + 1, 3)).astype(np.float32) for i in range(6)}
    tensors["key"] = np.arange(4, dtype=np.uint32)
    metadata = {f"field_{i}": json.dumps({"i": i}) for i in range(8)}
    # (safetensors 0.8's own `save` gives several byte strings for this input; not asserted:
    # safetensors is not pinned, and a release that sorts the header would be welcome)
    files = [tmp_path / f"{i}.safetensors" for i in range(20)]
    for f in files:
        save_safetensors(f, tensors, metadata)
    assert len({f.read_bytes() for f in files}) == 1
    data = files[0].read_bytes()
    n = int.from_bytes(data[:8], "little")
    assert n % 8 == 0  # the tensors' data starts 8-byte aligned
    with safe_open(str(files[0]), framework="numpy") as f:
        assert f.metadata() == metadata
        assert sorted(f.keys()) == sorted(tensors)
        for k, v in tensors.items():
            got = f.get_tensor(k)
            assert got.dtype == v.dtype and np.array_equal(got, v), k
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)  # no .tmp
