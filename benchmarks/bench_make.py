"""Issue 12: ``vsprite make`` on the mouse clip as a fresh process, per stage.

``vsprite make ../shared/data/mouse_openfield_dlc.mp4 --ignore 0,0,640,45`` (warm
compile caches), MAKE_REPEAT runs alternating with the reference: the same
command of another source tree (``VSPRITES_BASE_SRC``, e.g. the code before a
change) when given. Per run: wall and CPU time (user + system of the child
process), each stage's wall and CPU seconds (the ``stages:`` and ``stages CPU:``
lines ``make`` prints) and the load average beside it; per version the median
of each. The machine is shared, so the CPU time is the measure and the wall
time only a note. Also the share of the usable samples the graph keeps alive
(target ≥ 90 %). Target: ≤ 60 s wall on a quiet machine.
"""
from __future__ import annotations

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ._harness import DATA, row

STAGE = "make"
#: The mouse clip's caption band, left out of extraction (as in README's demo).
MOUSE_IGNORE = "0,0,640,45"
#: ``vsprite make`` runs per code version (alternating), for medians.
MAKE_REPEAT = 2
#: Source tree of the reference version (optional).
BASE_SRC = os.environ.get("VSPRITES_BASE_SRC")


def _vsprite(src: str | None, *args) -> subprocess.CompletedProcess:
    env = dict(os.environ, **({"PYTHONPATH": src} if src else {}))
    return subprocess.run([sys.executable, "-m", "videosprites", *map(str, args)], check=True,
                          capture_output=True, text=True, env=env)


def make_time(video: Path, out: Path, src: str | None) -> tuple[float, float, str]:
    """Wall and CPU seconds (user + system, the child's) of ``vsprite make``, and what it printed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = _vsprite(src, "make", video, "--ignore", MOUSE_IGNORE, "-o", out)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), proc.stdout


def stage_seconds(text: str, title: str) -> dict[str, float]:
    """{stage: seconds} from make's ``TITLE: extract 20.1 s, features 3.2 s, ...`` line."""
    line = next((ln for ln in text.splitlines() if ln.startswith(f"{title}: ")), "")
    parts = (p.rsplit(" ", 2) for p in line.split(": ", 1)[1].split(", ")) if line else ()
    return {name: float(t) for name, t, _ in parts}


def _median_stages(runs: list[dict], key: str) -> dict[str, float]:
    names = runs[0][key]
    return {name: statistics.median(r[key][name] for r in runs) for name in names}


def _table(stages: dict[str, float]) -> str:
    return ", ".join(f"{name} {t:.1f}" for name, t in stages.items()) + f" (sum {sum(stages.values()):.1f})"


def mouse_rows(root: Path) -> list[dict]:
    video = DATA / "mouse_openfield_dlc.mp4"
    if not video.is_file():
        print("bench_make: mouse skipped, ../shared/data absent")
        return []
    versions = {"new": None, **({"base": BASE_SRC} if BASE_SRC else {})}
    runs = {name: [] for name in versions}
    for src in versions.values():
        _vsprite(src, "warmup")          # compile caches of each source tree, not timed
    for k in range(MAKE_REPEAT):
        for name, src in versions.items():
            out = root / f"mouse_{name}{k}"
            wall, cpu, text = make_time(video, out, src)
            runs[name].append({"wall": wall, "cpu": cpu, "load": os.getloadavg()[0],
                               "stages": stage_seconds(text, "stages"), "cpu_stages": stage_seconds(text, "stages CPU"),
                               "graph": json.loads((out / "metric.json").read_text())["report"]["graph"]})
            print("   ", name, k, json.dumps(runs[name][-1]["cpu_stages"]), f"{wall:.1f} s wall, {cpu:.1f} s CPU",
                  flush=True)
            shutil.rmtree(out)
    med = {name: {"wall": statistics.median(r["wall"] for r in v), "cpu": statistics.median(r["cpu"] for r in v),
                  "cpu_stages": _median_stages(v, "cpu_stages") if v[0]["cpu_stages"] else {}}
           for name, v in runs.items()}

    def each(name: str) -> str:
        return "; ".join(f"{r['wall']:.1f} s (CPU {r['cpu']:.1f}, load {r['load']:.1f})" for r in runs[name])

    g = runs["new"][-1]["graph"]
    ref, ratio, base_note = "", "", ""
    if BASE_SRC:
        b = med["base"]
        ref = f"{b['wall']:.1f} s wall, {b['cpu']:.1f} s CPU ({BASE_SRC})"
        ratio = f"{b['cpu'] / med['new']['cpu']:.2f}× CPU"
        base_note = f"; base: {each('base')}" + (f"; base stage CPU s: {_table(b['cpu_stages'])}"
                                                    if b["cpu_stages"] else "")
    return [row(STAGE, f"mouse: `vsprite make` as a fresh process, median of {MAKE_REPEAT}",
                f"{med['new']['wall']:.1f} s wall, {med['new']['cpu']:.1f} s CPU", ref, ratio,
                notes=f"--ignore {MOUSE_IGNORE}; alternating, warm compile caches, {os.cpu_count()} cores shared "
                      f"(load average after each run beside it); new: {each('new')}; new stage CPU s (median): "
                      f"{_table(med['new']['cpu_stages'])}{base_note}; graph keeps {g['samples_kept']} of "
                      f"{g['samples']} samples, {g['samples_alive']} alive with a choice "
                      f"({100 * g['samples_alive'] / g['samples_usable']:.0f} % of the {g['samples_usable']} usable); "
                      "targets ≥ 90 %, ≤ 60 s on a quiet machine")]


def run(quick: bool) -> list[dict]:
    with tempfile.TemporaryDirectory() as tmp:
        return mouse_rows(Path(tmp))
