"""A full disk (issue 10): on a small tmpfs filled up, every writing command
ends with one line "no space left on … ; nothing was changed", exit code 2, no
traceback and no crash (HDF5 would segfault at exit), and every file it would
have replaced is intact, with no temp file left. Skipped where a tmpfs cannot
be mounted (not root, or a container without CAP_SYS_ADMIN)."""
from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from pathlib import Path

import pytest

import hostile
from conftest import assert_clean_error, run_cli

MOUNT_MB = 24


@pytest.fixture(scope="module")
def tmpfs(tmp_path_factory):
    where = tmp_path_factory.mktemp("full")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={MOUNT_MB}m", "tmpfs", str(where)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip() or 'mount failed'}); "
                    "run as root with CAP_SYS_ADMIN to test a full disk")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


@pytest.fixture
def full(tmpfs):
    """A project copy on the tmpfs, with the rest of the space filled but
    ``free`` bytes (call it), and the filler removed afterwards."""
    made: list[Path] = []

    def fill(free: int) -> Path:
        folder = hostile.project_copy(tmpfs / f"P{uuid.uuid4().hex[:6]}")
        made.append(folder)
        filler = tmpfs / f".filler-{uuid.uuid4().hex[:6]}"
        made.append(filler)
        room = shutil.disk_usage(tmpfs).free - free
        with open(filler, "wb") as f:
            while room > 0:
                room -= f.write(b"\0" * min(room, 1 << 20))
        return folder
    yield fill
    for p in made:
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)


def _refused(proc, before: dict, folder: Path) -> None:
    """Exit 2 (not −11, a segfault), one line, and the folder as it was but for
    the resumable ``*.partial`` file of finished blocks, which the line names."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert_clean_error(proc, "no space left", "nothing was changed")
    after = hostile.snapshot(folder)
    kept = [name for name in set(after) - set(before) if name.endswith(".h5.partial")]
    assert all(name in proc.stderr for name in kept), proc.stderr
    assert {k: v for k, v in after.items() if k not in kept} == before


#: Free bytes past the write protocol's margin: the space check passes and the
#: disk fills while the output is being written.
PAST_MARGIN = 3 << 19
WRITERS = {  # command → argv after the project folder
    "train": ("-q",),
    "control": ("-q",),
    "features": ("--dense", "-q"),
    "label --estimate": ("--estimate", "--pairs", "50000", "--seed", "7", "-q"),
    "path": ("--path", "20,20 120,20 120,100", "-o", "{P}/out/s.json", "-q"),
    "export": ("-o", "{P}/out/player",),
    "render": ("--original", "-o", "{P}/out/r.mp4", "-q"),
    "steer": ("--commands", "E:30,N:30", "-o", "{P}/out/s.mp4", "-q"),
}
#: Outputs larger than PAST_MARGIN (lossless FFV1 video, PNG frames, all pair features).
FILLING = {
    "render .mkv": ("render", "--original", "-o", "{P}/out/r.mkv", "-q"),
    "render PNG frames": ("render", "--original", "-o", "{P}/out/frames", "-q"),
    "steer .mkv": ("steer", "--commands", "E:150,N:150", "-o", "{P}/out/s.mkv", "-q"),
    "features": ("features", "--dense", "-q"),
}


def _run(folder: Path, command: str, argv) -> subprocess.CompletedProcess:
    """Run ``vsprite COMMAND FOLDER ARGV`` after snapshotting ``folder``; returns (proc, snapshot)."""
    if command == "features":  # make it recompute: the old features.h5 stays beside it meanwhile
        (folder / "features.h5").rename(folder / "features.old.h5")
    before = hostile.snapshot(folder)
    proc = run_cli(command, folder, *[a.replace("{P}", str(folder)) for a in argv], cwd=folder, timeout=300)
    return proc, before


@pytest.mark.parametrize("name", WRITERS, ids=str)
def test_a_full_disk_changes_nothing(name, full):
    folder = full(0)
    _refused(*_run(folder, name.split()[0], WRITERS[name]), folder)


@pytest.mark.slow
@pytest.mark.parametrize("name", FILLING, ids=str)
def test_a_disk_that_fills_while_writing_changes_nothing(name, full):
    folder = full(PAST_MARGIN)
    command, *argv = FILLING[name]
    _refused(*_run(folder, command, argv), folder)


def test_extract_on_a_full_disk_leaves_no_folder(full, tmpfs):
    full(PAST_MARGIN)  # enough for the start of sprites.h5, not all of it
    out = tmpfs / "E"
    proc = run_cli("extract", hostile.video(), "-o", out, "-q", timeout=300)
    assert_clean_error(proc, "no space left", "nothing was changed")
    assert not out.exists()
    assert not [p for p in tmpfs.iterdir() if p.name.endswith(".tmp")]


def test_labels_survive_a_full_disk_byte_for_byte(full):
    folder = full(0)
    labels = (folder / "labels.jsonl").read_bytes()
    proc = run_cli("label", folder, "--estimate", "--pairs", "50000", "--seed", "9", "-q", timeout=300)
    assert_clean_error(proc, "no space left")
    assert (folder / "labels.jsonl").read_bytes() == labels
    assert os.stat(folder / "labels.jsonl").st_size == len(labels)


def test_an_output_is_refused_before_the_work(full):
    """``-o`` is checked for room when the command starts (here a file and a
    folder output in folders that do not exist yet), not after a long search."""
    from videosprites import _outputs
    from videosprites.errors import DiskFullError

    folder = full(0)
    for check in (lambda p: _outputs.check_file(p / "s.json"), lambda p: _outputs.check_folder(p, "frames")):
        with pytest.raises(DiskFullError, match="no space left.*nothing was changed"):
            check(folder / "new" / "deeper")
    assert not (folder / "new").exists()
