"""Extraction speed against decoding alone, measured in the same run.

Target (issue 2): on the mouse clip (2330 frames, 640×480, ``--ignore
0,0,640,45``) extraction runs at ≥ 0.5 × the decode-only frame rate, with peak
memory < 1 GB, and finds the mouse in ≥ 99 % of the frames. Both are run in a
fresh process each (``_harness.in_child``), alternately, and the medians of the
repeats are compared.
"""
from __future__ import annotations

import statistics
import tempfile

from videosprites.extract import extract
from videosprites.video import iter_frames

from ._harness import DATA, in_child, row

MOUSE = ("mouse_openfield_dlc.mp4", (0, 0, 640, 45))
FISH = ("zebrafish_larva_cstart.mkv", None)


def decode_only(path: str) -> int:
    """The reference: stream every frame as gray, as extraction does; returns the count."""
    return sum(1 for _ in iter_frames(path, gray=True))


def extract_once(path: str, ignore) -> dict:
    """One full ``extract`` call (plate, matting, stack, sprites.h5, extract.png);
    imports are done before the clock starts, numba's cache load is timed."""
    with tempfile.TemporaryDirectory() as out:
        lib = extract(path, out, ignore=ignore)
        return {"found": lib.n, "frames": lib.source["frames"]}


def run(quick: bool = False) -> list[dict]:
    name, ignore = FISH if quick else MOUSE
    path = str(DATA / name)
    in_child("benchmarks.bench_extract:extract_once", path=path, ignore=ignore)  # numba cache, file cache
    decode, ours, peaks = [], [], []
    for _ in range(1 if quick else 3):
        frames, seconds, _ = in_child("benchmarks.bench_extract:decode_only", path=path)
        decode.append(frames / seconds)
        got, seconds, peak = in_child("benchmarks.bench_extract:extract_once", path=path, ignore=ignore)
        ours.append(got["frames"] / seconds)
        peaks.append(peak)
    d, e = statistics.median(decode), statistics.median(ours)
    workload = f"{name}, {got['frames']} frames" + (f", --ignore {','.join(map(str, ignore))}" if ignore else "")
    return [row("extract", workload, f"{e:.0f} frames/s (whole extract call)",
                f"{d:.0f} frames/s decode-only (gray)", f"{e / d:.2f}× decode (target ≥ 0.5×)",
                max(peaks), f"object found in {got['found']}/{got['frames']} frames "
                f"({100 * got['found'] / got['frames']:.1f} %); extract runs: "
                + ", ".join(f"{v:.0f}" for v in ours) + " fps; decode runs: "
                + ", ".join(f"{v:.0f}" for v in decode) + " fps")]
