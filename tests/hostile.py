"""A tiny real project (synthetic fish → every stage) built once per test
process, and helpers to snapshot a folder, for the bad-input corpus
(test_bad_input.py, test_disk_full.py, test_servers.py)."""
from __future__ import annotations

import atexit
import functools
import hashlib
import shutil
import tempfile
from pathlib import Path

STAGE_FILES = ("sprites.h5", "features.h5", "labels.jsonl", "metric.json", "transitions.h5", "control.h5")


@functools.lru_cache(maxsize=1)
def _built() -> Path:
    from videosprites.extraction.extract import extract
    from videosprites.similarity.features import compute_features
    from videosprites.project.learn import label_folder
    from videosprites.project.learn import train
    from videosprites.project.control import make_tables
    from videosprites.synth import synthesize

    root = Path(tempfile.mkdtemp(prefix="vsprite-hostile-"))
    atexit.register(shutil.rmtree, root, True)
    folder = root / "P"
    synthesize(root / "fish.mp4", frames=150, size=(160, 120))
    extract(root / "fish.mp4", folder)
    compute_features(folder)
    label_folder(folder, truth=root / "fish.pose.csv", n_pairs=1500)
    train(folder)
    make_tables(folder)
    return folder


def project_copy(dest: Path) -> Path:
    """A fresh copy of the built project at ``dest`` (its stage files and out/)."""
    shutil.copytree(_built(), dest)
    return dest


def video() -> Path:
    """The synthetic video the project was made from."""
    return _built().parent / "fish.mp4"


def snapshot(folder: Path) -> dict[str, str]:
    """Relative path → SHA-256 of every file (and '/' for every folder) under ``folder``."""
    out = {}
    for p in sorted(Path(folder).rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = "/" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out
