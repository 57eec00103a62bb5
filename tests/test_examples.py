"""The scripts in examples/ run as a user would run them and make what they say."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from videosprites.video import probe

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run_example(name: str, folder: Path) -> str:
    """Run ``python examples/NAME FOLDER`` from ``folder``'s parent; return stdout."""
    done = subprocess.run([sys.executable, str(EXAMPLES / name), str(folder)], cwd=folder.parent,
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> tuple[Path, str]:
    """The project made by examples/script_a_path.py (steer.py reuses it)."""
    folder = tmp_path_factory.mktemp("examples") / "project"
    return folder, run_example("script_a_path.py", folder)


def test_script_a_path_follows_the_rectangle(project):
    folder, out = project
    assert "finished: True" in out and "followed poorly" not in out
    # The only warning allowed: the 500-sample clip replays footage within 5 s
    # (measured 20 % of the 443 frames at the path's revisit cost 3τ).
    assert all("replays what it just showed" in ln for ln in out.splitlines() if ln.startswith("warning")), out
    doc = json.loads((folder / "out" / "rectangle.json").read_text())
    m = doc["measures"]
    assert doc["search"]["finished"] and m["max_deviation_bl"] < 0.5
    assert doc["canvas"] == [320, 240] and len(doc["frames"]) == m["frames"]
    assert probe(folder / "out" / "rectangle.mp4").frames == m["frames"]
    assert (folder / "out" / "rectangle.png").stat().st_size > 0


def test_steer_reuses_the_project_and_exports_the_player(project):
    folder, _ = project
    made = (folder / "transitions.h5").stat().st_mtime_ns
    out = run_example("steer.py", folder)
    assert "0 dead ends" in out
    assert (folder / "transitions.h5").stat().st_mtime_ns == made  # not rebuilt
    assert probe(folder / "out" / "steer-api.mp4").frames == 255
    bundle = folder / "out" / "player"
    assert {"index.html", "player.js", "atlas.png", "plate.png", "vsprite-data.js"} <= \
        {p.name for p in bundle.iterdir()}
