"""Fetch the four sample clips the tests and benchmarks use into a folder
(``make data`` → ``../shared/data``), from their upstream sources, checked by
SHA-256 (see the folder's README for what each clip shows and its license).

- the mouse and the spider are copied byte for byte from GitHub at a fixed commit
  (``sha256sum -c data.sha256`` checks them);
- the stytra fish is the HDF5 array in the stytra 0.8.34 wheel from PyPI
  (``pip download``), checked by the SHA-256 of that file, written to FFV1;
- the C-start fish is 98 TIFFs from GitHub, cropped to rows 128–383 and columns
  362–617 and written to FFV1.

Matroska files carry a random segment id, so the two converted clips are checked
by the SHA-256 of their decoded gray frames instead of their bytes.

Usage: ``python tools/get_data.py DEST [NAME ...]`` (skips clips already there).
"""
from __future__ import annotations

import hashlib
import subprocess
import sys
import tempfile
import urllib.request
import zipfile
from pathlib import Path

import av
import h5py
import numpy as np

GITHUB = "https://raw.githubusercontent.com"
COPIES = {  # name: URL; the bytes' SHA-256 is in data.sha256
    "mouse_openfield_dlc.mp4": f"{GITHUB}/DeepLabCut/DeepLabCut/2df0f46c8c8c56c8238b46b3d58384163bafb2f0"
                               "/examples/openfield-Pranav-2018-10-30/videos/m3v1mp4.mp4",
    "spider_web_tracktor.mp4": f"{GITHUB}/vivekhsridhar/tracktor/3a2537aada178fc4dc190f04e45830a368ab3b5f"
                               "/videos/spider_video.mp4",
}
STYTRA = ("stytra==0.8.34", "stytra/examples/assets/fish_free_compressed.h5",
          "59f30631c763edb7324149e1de62b837e4a420e8276d489669a24401d29d4dd7")
CSTART = (f"{GITHUB}/MiningMyBusiness/LarvalZebrafishTracker/64b63a72fb14d29875bfd2d66031d105cfc7a9fe"
          "/Data/OneFish_Trial_1/10_10_2017_Trial_5_fish2_C001H001S0001{:06d}.tif", range(500, 598))
#: SHA-256 of the decoded (frames, H, W) uint8 gray array of each converted clip.
FRAMES_SHA256 = {
    "zebrafish_larva_stytra.mkv": "274a1a8c10d59f9b1af18d3331866516ac2c1f8e6ca544e029a31dd0e87c2b3e",
    "zebrafish_larva_cstart.mkv": "430cd7f9cd4bbd937184d34e9d5d02a374a24805e9c468707d3fcc293aeda223",
}


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def gray_frames(path: Path) -> np.ndarray:
    """(frames, H, W) uint8 gray frames of a video."""
    with av.open(str(path)) as c:
        return np.stack([f.to_ndarray(format="gray") for f in c.decode(video=0)])


def frames_ok(path: Path, name: str) -> bool:
    """Whether ``path`` decodes to the frames of clip ``name`` (:data:`FRAMES_SHA256`)."""
    try:
        return sha256(np.ascontiguousarray(gray_frames(path)).tobytes()) == FRAMES_SHA256[name]
    except (OSError, av.FFmpegError, ValueError):
        return False


def write_ffv1(frames: np.ndarray, path: Path, fps: int) -> None:
    """(frames, H, W) uint8 → lossless FFV1 gray8 Matroska, every frame a keyframe;
    written beside ``path`` and renamed once its decoded frames check out."""
    tmp = path.with_name(path.name + ".partial.mkv")
    with av.open(str(tmp), "w", format="matroska") as c:
        s = c.add_stream("ffv1", rate=fps)
        s.width, s.height, s.pix_fmt = frames.shape[2], frames.shape[1], "gray"
        s.codec_context.gop_size = 1
        for frame in frames:
            c.mux(s.encode(av.VideoFrame.from_ndarray(frame, format="gray")))
        c.mux(s.encode())
    if not frames_ok(tmp, path.name):
        tmp.unlink()
        raise SystemExit(f"get_data: {path.name} does not decode to the expected frames")
    tmp.replace(path)


def fetch(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=120) as r:
        return r.read()


def stytra(dest: Path) -> None:
    """The stytra wheel's fish array (385, 80, 210) → FFV1 at a nominal 30 fps."""
    package, member, digest = STYTRA
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", package, "-d", tmp],
                       check=True)
        with zipfile.ZipFile(next(Path(tmp).glob("*.whl"))) as whl:
            data = whl.read(member)
        if sha256(data) != digest:
            raise SystemExit(f"get_data: {member} has an unexpected SHA-256")
        (Path(tmp) / "fish.h5").write_bytes(data)
        with h5py.File(Path(tmp) / "fish.h5") as f:
            video = f["video"][()]
    write_ffv1(video, dest / "zebrafish_larva_stytra.mkv", fps=30)


def cstart(dest: Path) -> None:
    """98 1024×1024 TIFFs → the 256×256 crop (rows 128–383, columns 362–617), FFV1 at 25 fps."""
    url, numbers = CSTART
    crops = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in numbers:
            tif = Path(tmp) / f"{k}.tif"
            tif.write_bytes(fetch(url.format(k)))
            crops.append(gray_frames(tif)[0, 128:384, 362:618])
    write_ffv1(np.stack(crops), dest / "zebrafish_larva_cstart.mkv", fps=25)


MAKERS = {"zebrafish_larva_stytra.mkv": stytra, "zebrafish_larva_cstart.mkv": cstart}


def get(dest: Path, name: str) -> None:
    """Fetch clip ``name`` into ``dest`` unless it is there; a converted clip that
    is there but decodes to other frames is an error (it is not replaced)."""
    path = dest / name
    if name in MAKERS and path.exists() and not frames_ok(path, name):
        raise SystemExit(f"get_data: {path} is not the expected clip; move it away and run again")
    if path.exists():
        return
    print(f"get_data: {name}", flush=True)
    if name in MAKERS:
        MAKERS[name](dest)
    else:
        tmp = dest / (name + ".partial")
        tmp.write_bytes(fetch(COPIES[name]))
        tmp.replace(path)               # make data then runs sha256sum -c data.sha256


def main(dest: Path, names: list[str]) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    for name in names or [*COPIES, *MAKERS]:
        get(dest, name)


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/data"), sys.argv[2:])
