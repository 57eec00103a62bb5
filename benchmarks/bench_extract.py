"""Extraction speed against decoding alone, measured in the same run.

Target (issue 2): on the mouse clip (2330 frames, 640×480, ``--ignore
0,0,640,45``) extraction runs at ≥ 0.5 × the decode-only frame rate, with peak
memory < 1 GB, and finds the mouse in ≥ 99 % of the frames. Both are run in a
fresh process each (``_harness.in_child``), alternately, and the medians of the
repeats are compared.
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time

from videosprites.extract import extract
from videosprites.video import iter_frames

from ._harness import DATA, in_child, row

MOUSE = ("mouse_openfield_dlc.mp4", (0, 0, 640, 45))
FISH = ("zebrafish_larva_cstart.mkv", None)


def decode_only(path: str) -> dict:
    """The reference: stream every frame as gray, as extraction does; returns the
    count and the CPU seconds of all the process's threads."""
    cpu = time.process_time()
    frames = sum(1 for _ in iter_frames(path, gray=True))
    return {"frames": frames, "cpu": time.process_time() - cpu}


def extract_once(path: str, ignore) -> dict:
    """One full ``extract`` call (plate, matting, stack, sprites.h5, extract.png);
    imports are done before the clock starts, numba's cache load is timed."""
    cpu = time.process_time()
    with tempfile.TemporaryDirectory() as out:
        lib = extract(path, out, ignore=ignore)
        return {"found": lib.n, "frames": lib.source["frames"], "cpu": time.process_time() - cpu}


def run(quick: bool = False) -> list[dict]:
    name, ignore = FISH if quick else MOUSE
    path = str(DATA / name)
    in_child("benchmarks.bench_extract:extract_once", path=path, ignore=ignore)  # numba cache, file cache
    decode, ours, peaks, cpu = [], [], [], {"decode": [], "extract": []}
    for _ in range(1 if quick else 5):
        ref, seconds, _ = in_child("benchmarks.bench_extract:decode_only", path=path)
        decode.append(ref["frames"] / seconds)
        cpu["decode"].append(ref["cpu"])
        got, seconds, peak = in_child("benchmarks.bench_extract:extract_once", path=path, ignore=ignore)
        ours.append(got["frames"] / seconds)
        cpu["extract"].append(got["cpu"])
        peaks.append(peak)
    d, e = statistics.median(decode), statistics.median(ours)
    cd, ce = statistics.median(cpu["decode"]), statistics.median(cpu["extract"])
    workload = f"{name}, {got['frames']} frames" + (f", --ignore {','.join(map(str, ignore))}" if ignore else "")
    return [row("extract", workload, f"{e:.0f} frames/s (whole extract call)",
                f"{d:.0f} frames/s decode-only (gray)", f"{e / d:.2f}× decode (target ≥ 0.5×)",
                max(peaks), f"object found in {got['found']}/{got['frames']} frames "
                f"({100 * got['found'] / got['frames']:.1f} %); runs: extract "
                + ", ".join(f"{v:.0f}" for v in ours) + ", decode " + ", ".join(f"{v:.0f}" for v in decode)
                + f" fps; CPU s (all threads): decode {cd:.1f}, extract {ce:.1f} (ratio {cd / ce:.2f}); "
                f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")]
