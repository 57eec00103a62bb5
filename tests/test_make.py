"""`vsprite make`: the extract options reach extraction, bad ones stop it cleanly."""
from __future__ import annotations

import json
import os

from conftest import assert_clean_error
from videosprites.library import SpriteLibrary


def test_make_passes_the_extract_options(cstart, tmp_path, cli):
    proc = cli("make", cstart, "-o", tmp_path / "p", "--ignore", "0,0,256,8", "--canvas", "48")
    assert proc.returncode == 0, proc.stderr
    lib = SpriteLibrary.load(tmp_path / "p" / "sprites.h5")
    assert lib.params["ignore"] == [0, 0, 256, 8] and lib.stack.shape[1:] == (48, 48, 4)
    assert (tmp_path / "p" / "control.h5").is_file()
    # one summary line per stage, agreeing with what the stages wrote
    said = {ln.split(":", 1)[0]: ln for ln in proc.stdout.splitlines()}
    assert {"extract", "features", "labels", "train", "control"} <= set(said)
    assert said["extract"].startswith(f"extract: {lib.n} samples")
    report = json.loads((tmp_path / "p" / "metric.json").read_text())["report"]
    g = report["graph"]
    assert f"graph keeps {g['samples_kept']} of {g['samples']} samples" in said["train"]
    assert "against the rough estimator's own labels, not ground truth" in said["train"]
    est = report["labels"]["estimate"]
    assert f"{est['1']} acceptable + {est['0']} unacceptable by estimate" in said["labels"]
    assert "sweeps" in said["control"]
    for title in ("stages", "stages CPU"):   # wall and CPU seconds per stage
        took = dict(part.rsplit(" ", 2)[:2] for part in said[title].split(": ", 1)[1].split(", "))
        assert list(took) == ["extract", "features", "estimate", "train", "control"]
        assert all(float(t) >= 0 for t in took.values())
    assert "check, steering E:45" in proc.stdout and "naturalness:" in proc.stdout  # issue 11


def test_make_with_a_bad_extract_option_writes_nothing(cstart, tmp_path, cli):
    assert_clean_error(cli("make", cstart, "-o", tmp_path / "q", "--ignore", "0,0,9999,8"), "--ignore")
    assert not (tmp_path / "q").exists()


def test_a_file_this_process_sealed_is_not_hashed_again(tmp_path, monkeypatch):
    """make's next stage trusts what this process just sealed and published; a
    file changed afterwards (a new key) is verified again and its damage caught."""
    import h5py
    import numpy as np
    import pytest

    from videosprites import _store
    from videosprites.errors import FormatError

    path = tmp_path / "a.h5"
    with _store.h5_output(path) as f:
        f.create_dataset("x", data=np.arange(4096, dtype=np.int64))
    hashed = []
    digest = _store._digest
    monkeypatch.setattr(_store, "_digest", lambda ds, *kind: hashed.append(ds.name) or digest(ds, *kind))
    with h5py.File(path, "r") as f:
        _store.verify(f, path)
        offset = f["x"].id.get_offset()
    assert hashed == []
    with open(path, "r+b") as out:          # a bad sector over the values
        out.seek(offset)
        out.write(b"\xff" * 64)
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    with h5py.File(path, "r") as f, pytest.raises(FormatError, match="damaged"):
        _store.verify(f, path)
    assert hashed == ["/x"]
