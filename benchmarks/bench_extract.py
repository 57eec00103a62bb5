"""Extraction speed against decoding alone, measured in the same run, and the
quality targets of issue 13 (replay PSNR, identity, alpha, holes, the spider).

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

import numpy as np

from videosprites.extraction.extract import extract
from videosprites.extraction.pieces import LARGE_PIECE, MIN_PIECE, library_pieces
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
    return speed_rows(quick) + quality_rows(quick)


def speed_rows(quick: bool = False) -> list[dict]:
    """The speed row: extraction against decoding alone, alternating fresh processes."""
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


def replay_psnr(path: str) -> dict:
    """C-start target: PSNR of the lossless ``render --original`` replay against
    the source in the pixels differing from the plate by > 40 grey levels, all
    of them and only those within 15 px of the fish (found without the
    extractor: the largest blob of the 5×5-mean difference > 25). Sensor noise
    (σ ≈ 12.6) puts ~28 k isolated background pixels over 40 that no sprite
    should copy, which caps the first number near 19 dB."""
    from scipy import ndimage

    from videosprites.project.render import render_project

    with tempfile.TemporaryDirectory() as out:
        lib = extract(path, out)
        render_project(out, os.path.join(out, "replay.mkv"))
        plate = lib.background[..., 0].astype(float)
        se = {"all": 0.0, "near": 0.0}
        n = {"all": 0, "near": 0}
        for (_, src), (_, rep) in zip(iter_frames(path, gray=True), iter_frames(os.path.join(out, "replay.mkv"),
                                                                              gray=True)):
            d = np.abs(src - plate)
            fg = ndimage.uniform_filter(d, 5) > 25
            lab, k = ndimage.label(fg)
            near = ndimage.binary_dilation(lab == 1 + np.argmax(ndimage.sum(fg, lab, range(1, k + 1))),
                                           iterations=15)
            err = (src.astype(float) - rep) ** 2
            for key, m in (("all", d > 40), ("near", (d > 40) & near)):
                se[key] += err[m].sum()
                n[key] += int(m.sum())
    return {k: 10 * np.log10(255 ** 2 / (se[k] / n[k])) for k in se} | {"px": n}


def scene_truth(kind: str) -> dict:
    """Synthetic targets against ground truth: identity switches (unflagged
    samples > 4 px from the first creature's true centroid), alpha IoU of
    unflagged samples — binary (α > ½ against true α > ½, where an exactly
    half-covered pixel is a coin toss) and soft (Σ min(α, α_true) / Σ max(α,
    α_true), every partly covered pixel counted by its error) — and false
    foreground in the floor enclosed by legs."""
    from scipy import ndimage

    from videosprites import synth

    with tempfile.TemporaryDirectory() as out:
        video = os.path.join(out, "s.mp4")
        opts = dict(second=True, tail=True, drift=0.3) if kind == "crossing" else dict(creature="legged")
        csv = synth.synthesize(video, frames=300, size=(240, 180), seed=0, **opts)
        lib = extract(video, os.path.join(out, "p"))
        t = synth.load_pose(csv)
        good = lib.flags == 0
        err = np.hypot(lib.position[:, 0] - t["cx"][lib.frame], lib.position[:, 1] - t["cy"][lib.frame])
        ious, soft, holes = [], [], []
        for i in range(0, lib.n, 3):
            true = synth.true_alpha(csv, int(lib.frame[i]))
            ours = np.zeros_like(true)
            c, (x0, y0) = lib.crop(i), lib.crop_origin[i]
            ours[y0:y0 + c.shape[0], x0:x0 + c.shape[1]] = c[..., 3] / 255
            a, b = true > 0.5, ours > 0.5
            if good[i]:
                ious.append((a & b).sum() / (a | b).sum())
                soft.append(np.minimum(true, ours).sum() / np.maximum(true, ours).sum())
            holes.append(int((ndimage.binary_fill_holes(true > 0.02) & (true < 0.02) & b).sum()))
        return {"switches": int(((err > 4) & good).sum()), "unflagged": int(good.sum()), "n": lib.n,
                "merges": sum(e == "merge" for _, e in lib.events), "iou": float(np.median(ious)),
                "iou_p5": float(np.percentile(ious, 5)), "soft_iou": float(np.median(soft)),
                "soft_iou_p5": float(np.percentile(soft, 5)), "holes_p95": float(np.percentile(holes, 95)),
                "runs": int(len(np.unique(lib.run)))}


def spider_once(path: str) -> dict:
    """The spider clip with ``--pick`` on the small spider (766, 688 in frame 0)."""
    with tempfile.TemporaryDirectory() as out:
        lib = extract(path, out, pick=(766, 688))
        return {"n": lib.n, "frames": lib.source["frames"], "runs": int(len(np.unique(lib.run))),
                "flagged": int((lib.flags != 0).sum()), "merges": sum(e == "merge" for _, e in lib.events),
                "breaks": sum(e != "merge" for _, e in lib.events), "max_area": float(lib.area.max()),
                "median_area": float(np.median(lib.area)), "max_crop": lib.crop_shapes.max(0).tolist(),
                "x": [float(lib.position[:, 0].min()), float(lib.position[:, 0].max())],
                "y": [float(lib.position[:, 1].min()), float(lib.position[:, 1].max())]}


def mouse_pieces(path: str, ignore) -> dict:
    """:func:`videosprites.extraction.pieces.library_pieces` of the mouse's sprites."""
    with tempfile.TemporaryDirectory() as out:
        return library_pieces(extract(path, out, ignore=ignore))


def pieces_row() -> dict:
    """The mouse's alpha pieces not joined to the body (:func:`mouse_pieces`, in a fresh process)."""
    pc, _, _ = in_child("benchmarks.bench_extract:mouse_pieces", path=str(DATA / MOUSE[0]), ignore=MOUSE[1])
    return row("extract quality", f"{MOUSE[0]} --ignore 0,0,640,45: alpha pieces not joined to the body "
               f"(8-connected, ≥ {MIN_PIECE} px), all {pc['crops']} crops",
               f"{100 * pc['share']:.0f} % of crops with a piece, {pc['mean_pieces']:.1f} per crop, "
               f"median {pc['median_px']:.0f} px detached; {100 * pc['share_large']:.0f} % with one "
               f"≥ {LARGE_PIECE} px", "before the tail ridge (50bb8ed): 93 %, 2.7, 550 px; 76 % ≥ 100 px",
               "target ≤ 36 % (before the shadow-rim un-mixing)",
               notes="what is left: tails whose base is as light as the shadow beside the body "
                     "(docs/how-it-works.md, the tail on the shadow)")


def scene_row(kind: str) -> dict:
    """The row of :func:`scene_truth` (run in a fresh process) for ``kind`` "crossing" or "legged"."""
    got, _, _ = in_child("benchmarks.bench_extract:scene_truth", kind=kind)
    what = "fish + crossing second creature + thin faint tail + drift 0.3" if kind == "crossing" else "legged creature"
    return row("extract quality", f"synth {what}, 300 frames 240×180",
               f"{got['switches']} identity switches; IoU median {got['iou']:.3f} (p5 {got['iou_p5']:.3f}), "
               f"soft {got['soft_iou']:.3f} (p5 {got['soft_iou_p5']:.3f}); "
               f"false fg in enclosed holes p95 {got['holes_p95']:.0f} px",
               "truth: pose CSV + true_alpha", "targets: 0 switches, IoU ≥ 0.95, holes p95 ≤ 5 px",
               notes=f"{got['unflagged']}/{got['n']} unflagged, {got['merges']} merges, {got['runs']} runs; "
                     "IoU: α > ½ against true α > ½; soft: Σ min(α, α_true) / Σ max")


def quality_rows(quick: bool) -> list[dict]:
    """The issue-13 targets: C-start replay PSNR, synthetic truth, the spider."""
    psnr, _, _ = in_child("benchmarks.bench_extract:replay_psnr", path=str(DATA / FISH[0]))
    rows = [row("extract quality", f"{FISH[0]}: lossless render --original vs source, px with |I − B| > 40",
                f"{psnr['near']:.1f} dB within 15 px of the fish ({psnr['px']['near']} px)",
                f"{psnr['all']:.1f} dB over all {psnr['px']['all']} px", "target ≥ 28 dB (was 17.7)",
                notes="sensor noise σ ≈ 12.6 puts isolated background px over 40 that no sprite "
                      "copies: they cap the all-pixel figure near 19 dB")]
    rows += [scene_row(kind) for kind in ("crossing", "legged")]
    if not quick:
        rows.append(pieces_row())
        sp, seconds, peak = in_child("benchmarks.bench_extract:spider_once", path=str(DATA / "spider_web_tracktor.mp4"))
        rows.append(row("extract quality", "spider_web_tracktor.mp4 --pick 766,688 (small spider)",
                        f"{sp['n']}/{sp['frames']} sprites, {sp['runs']} runs, {sp['merges']} merges, "
                        f"{sp['breaks']} identity breaks, {sp['flagged']} flagged",
                        f"{sp['frames'] / seconds:.0f} frames/s", "target: one identity, no sprite of the large "
                        "spider, its shadow or the wall", peak,
                        notes=f"largest sprite {sp['max_area']:.0f} px (median {sp['median_area']:.0f}), largest crop "
                              f"{sp['max_crop']} px; centroids x {sp['x'][0]:.0f}–{sp['x'][1]:.0f}, "
                              f"y {sp['y'][0]:.0f}–{sp['y'][1]:.0f} (the small spider's path)"))
    return rows


def main() -> None:
    """``python -m benchmarks.bench_extract --speed`` (``--quality``): rerun the speed
    row (the quality rows) alone, keeping the other stored rows, and rewrite
    docs/benchmarks.md."""
    import argparse
    import json

    from ._harness import RESULTS, save_rows
    from .__main__ import write_table

    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_extract")
    which = ap.add_mutually_exclusive_group(required=True)
    which.add_argument("--speed", action="store_true", help="the speed row only")
    which.add_argument("--quality", action="store_true", help="the quality rows only")
    speed = ap.parse_args().speed
    stored = json.loads((RESULTS / "extract.json").read_text())["rows"]
    kept = [r for r in stored if (r["stage"] == "extract") != speed]
    save_rows("extract", speed_rows() + kept if speed else kept + quality_rows(False))
    print(f"wrote {write_table()}")


if __name__ == "__main__":
    main()
