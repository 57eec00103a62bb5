"""Shared fixtures: the sample videos in ../shared/data and a CLI runner."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data"


def data_file(name: str) -> Path:
    """Path of a shared sample video, skipping the test when it is absent."""
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"{path} is not here: `make data` downloads the sample clips")
    return path


@pytest.fixture
def cstart() -> Path:
    return data_file("zebrafish_larva_cstart.mkv")


@pytest.fixture
def stytra() -> Path:
    return data_file("zebrafish_larva_stytra.mkv")


@pytest.fixture
def mouse() -> Path:
    return data_file("mouse_openfield_dlc.mp4")


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``python -m videosprites ARGS`` and return the completed process."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "videosprites", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture
def cli(capsys):
    """In-process ``vsprite ARGS`` (no interpreter start-up) → CompletedProcess
    with the exit code and the captured stdout/stderr, for :func:`assert_clean_error`."""
    from videosprites.cli import main

    def run(*args) -> subprocess.CompletedProcess:
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:  # argparse errors
            rc = exc.code
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(args, rc, out, err)
    return run


def assert_clean_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    """Exit code 2, a single line on stderr containing ``words``, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), (w, lines[0])


CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]


@pytest.fixture(scope="session")
def browser():
    """Debian's headless chromium driven by Playwright (no browser download)."""
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed (make test installs it)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    """A fresh page that fails the test on any JavaScript error."""
    ctx = browser.new_context(viewport={"width": 1024, "height": 768})
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(str(exc)))
    yield pg
    ctx.close()
    assert not errors, f"JavaScript errors: {errors}"


# ---------------------------------------------------------------- the synthetic fish

@pytest.fixture(scope="session")
def synthetic_fish(tmp_path_factory):
    """Factory ``synthetic_fish(frames=600, size=(320, 240), seed=0)`` → a folder
    holding ``fish.mp4``, its ground-truth ``fish.pose.csv`` and the extracted
    ``sprites.h5`` (extract's defaults), made once per session for each parameter
    set, so test modules asking for the same clip share it. Read-only: copy it
    with :func:`project_copy` before a stage writes into it."""
    made: dict[tuple, Path] = {}

    def make(frames: int = 600, size: tuple[int, int] = (320, 240), seed: int = 0) -> Path:
        key = (frames, tuple(size), seed)
        if key not in made:
            from videosprites.extraction.extract import extract
            from videosprites.synth import synthesize

            folder = tmp_path_factory.mktemp(f"fish{frames}")
            synthesize(folder / "fish.mp4", frames=frames, size=size, seed=seed)
            extract(folder / "fish.mp4", folder)
            made[key] = folder
        return made[key]
    return make


def project_copy(src: Path, dst: Path) -> Path:
    """A private copy of the project folder ``src`` at ``dst`` (which must not exist)."""
    import shutil

    shutil.copytree(src, dst)
    return dst
