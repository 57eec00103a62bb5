"""The per-user digest cache (``_store.folder_digest``): inputs checked by
``check_fresh`` are hashed once across processes, and a changed file is still
found changed — also one rewritten in place with the same size and its mtime
set back; nothing is written into the project."""
from __future__ import annotations

import hashlib
import json
import os
import time

import pytest

from videosprites import _store
from videosprites.errors import StaleError


def _new_process(monkeypatch):
    """Forget this process's digests, as a new command would."""
    monkeypatch.setattr(_store, "_DIGESTS", {})
    monkeypatch.setattr(_store, "_VERIFIED", set())


@pytest.fixture(autouse=True)
def cache_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "videosprites" / "digests.json"


def _aged(path, monkeypatch):
    """Let a file written just now count as settled (RACY_NS 0), after one clock tick."""
    monkeypatch.setattr(_store, "RACY_NS", 0)
    time.sleep(0.05)


def test_a_digest_is_hashed_once_across_processes(tmp_path, monkeypatch, cache_home):
    (tmp_path / "p").mkdir()
    src = tmp_path / "p" / "sprites.h5"
    src.write_bytes(os.urandom(4096))
    want = hashlib.sha256(src.read_bytes()).hexdigest()
    _aged(src, monkeypatch)
    assert _store.folder_digest(src) == want
    assert json.loads(cache_home.read_text())[str(src.resolve())]["sha256"] == want
    assert [p.name for p in (tmp_path / "p").iterdir()] == ["sprites.h5"]  # the project as it was
    _new_process(monkeypatch)
    monkeypatch.setattr(hashlib, "file_digest", lambda *a: pytest.fail("hashed again"))
    assert _store.folder_digest(src) == want


def test_a_file_changed_in_place_with_its_mtime_set_back_is_hashed_again(tmp_path, monkeypatch):
    src = tmp_path / "features.h5"
    src.write_bytes(b"a" * 1000)
    _aged(src, monkeypatch)
    first = _store.folder_digest(src)
    st = src.stat()
    with open(src, "r+b") as f:  # same inode, same size
        f.write(b"b")
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns))  # mtime as before; ctime moves on
    assert (src.stat().st_size, src.stat().st_mtime_ns, src.stat().st_ino) == (st.st_size, st.st_mtime_ns,
                                                                                  st.st_ino)
    _new_process(monkeypatch)
    assert _store.folder_digest(src) == hashlib.sha256(src.read_bytes()).hexdigest() != first
    with pytest.raises(StaleError, match="features.h5 changed"):
        _store.check_fresh(tmp_path / "transitions.h5", {"features.h5": first}, tmp_path)


def test_a_file_changed_moments_ago_is_not_remembered(tmp_path, cache_home):
    src = tmp_path / "labels.jsonl"
    src.write_text("{}\n")
    assert _store.folder_digest(src) == hashlib.sha256(b"{}\n").hexdigest()
    assert not cache_home.exists()  # within RACY_NS of its last change


def test_a_cache_that_cannot_be_written_only_costs_the_hashing(tmp_path, monkeypatch, cache_home):
    src = tmp_path / "transitions.h5"
    src.write_bytes(b"x" * 10)
    _aged(src, monkeypatch)
    monkeypatch.setattr(_store, "write_json", lambda *a: (_ for _ in ()).throw(PermissionError(13, "no")))
    assert _store.folder_digest(src) == hashlib.sha256(b"x" * 10).hexdigest()
    assert not cache_home.exists()
