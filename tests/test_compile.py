"""What numba compiles: one specialisation per kernel where the types are fixed
(so that ``vsprite warmup`` covers what every command passes), and the warm-up's
gray clip."""
from __future__ import annotations

import numpy as np

from videosprites.extraction import matte as _matte
from videosprites import warmup
from videosprites.extraction import preload


def test_difference_compiles_once_for_a_frame_and_a_box_of_it():
    """A whole frame is C-contiguous, a box of it a strided view: both give the
    numpy twin's result from one compiled specialisation per kernel."""
    rng = np.random.default_rng(0)
    for shape in ((40, 50, 3), (40, 50)):
        image = rng.integers(0, 256, shape, dtype=np.uint8)
        plate = rng.integers(0, 256, shape).astype(np.int16)
        keep = rng.random(shape[:2]) < 0.8
        lut = np.clip(np.arange(256) * 1.1, 0, 255).astype(np.uint8)
        for box in (np.s_[:, :], np.s_[5:30, 7:41]):
            got = _matte.difference(image[box], plate[box], keep[box], lut)
            np.testing.assert_array_equal(got, _matte.difference_reference(image[box], plate[box],
                                                                           keep[box], lut))
    assert len(_matte._difference_kernel.signatures) == 1
    assert len(_matte._difference_gray.signatures) == 1


def test_warm_up_gray_clip_takes_extracts_gray_path(tmp_path):
    """The warm-up's gray copy of the colour clip is matted by the gray kernels
    (extract records ``gray``), the colour clip by the colour ones."""
    from videosprites.extraction.extract import extract
    from videosprites.synth import synthesize

    synthesize(tmp_path / "fish.mp4", frames=30, size=(160, 120), seed=1)
    warmup.gray_copy(tmp_path / "fish.mp4", tmp_path / "gray.mp4")
    assert extract(tmp_path / "gray.mp4", tmp_path / "g").params["gray"] is True
    assert extract(tmp_path / "fish.mp4", tmp_path / "c").params["gray"] is False


def test_warm_up_shadow_path_compiles_what_a_shadowed_object_needs():
    """After the warm-up's shadow path, a tracker on a shadow-casting object (a
    box of the frame in a bigger plate) compiles no new specialisation of the
    shadow-only kernels (the ridge, the rim, the speck drop)."""
    from videosprites.extraction import morph, pieces, thin
    from videosprites.extraction.track import SHADOWED, Tracker

    kernels = (thin._ridge_kernel, morph._rim_kernel, pieces._speck_kernel)
    preload.step_shadowed()
    before = [len(k.signatures) for k in kernels]
    assert min(before) >= 1
    frame = np.full((260, 360), 180, np.uint8)
    frame[10:250, 20:340] = preload.shadowed_frame()
    tracker = Tracker(np.full(frame.shape, 180, np.uint8), threshold=40, noise=1.5, feather=3)
    for _ in range(SHADOWED + 2):
        tracker.step(frame)
    assert tracker.shadowed
    assert [len(k.signatures) for k in kernels] == before


def test_warm_up_turn_check_compiles_the_eased_turns_image_check():
    """After the warm-up's turn check, the image check of eased turns on a
    library-sized stack (rows picked by fancy indexing, as rendering does)
    compiles no new specialisation."""
    from videosprites.render import ease

    warmup.turn_check()
    before = len(ease._flip_kernel.signatures)
    assert before >= 1
    rng = np.random.default_rng(1)
    stack = rng.integers(0, 256, (30, 16, 16, 4), dtype=np.uint8)
    heads = rng.uniform(0, 2 * np.pi, 30)
    ease.flipped_jumps(stack, heads, rng.integers(0, 30, 12), rng.integers(0, 30, 12))
    assert len(ease._flip_kernel.signatures) == before


_PRELOAD_CHECK = """
import numpy as np, numba
from videosprites.extraction import alpha, matte, morph, pieces, preload, thin, track

def signatures():
    return {f"{m.__name__}.{n}": len(k.signatures) for m in (alpha, matte, morph, pieces, thin, track)
            for n, k in vars(m).items() if isinstance(k, numba.core.registry.CPUDispatcher)}

preload.step_shadowed(raw=True, ignore=True, feather=3)
before = signatures()
padded = np.full((260, 384), 180, np.uint8)   # a decoder's padded rows: the frame is a strided view
padded[10:250, 20:340] = preload.shadowed_frame()
frame = padded[:, :360]
tracker = track.Tracker(np.full(frame.shape, 180, np.uint8), threshold=40, noise=1.5, feather=3,
                        ignore=(0, 0, 360, 4), lut=np.arange(256, dtype=np.uint8))
for _ in range(track.SHADOWED + 2):
    tracker.step(frame)
assert tracker.shadowed
padded[10:250, 20:340] = preload.with_piece(preload.shadowed_frame())
tracker.step(frame)
assert len(morph._join_kernel.signatures) >= 1
after = signatures()
print(sum(before.values()), [k for k in after if after[k] != before[k]])
"""


def test_extraction_preload_makes_the_matting_threads_kernels():
    """In a fresh process, extraction's preload for a gray video read as raw
    luma with an ignored region (``extraction.preload.step_shadowed``) makes every
    kernel specialisation that tracking a shadow-casting object in such a video
    (a strided frame, a luma table, a keep mask; a piece cut off, which
    join_pieces joins back) then uses: the stream's matting thread loads nothing new."""
    import subprocess
    import sys

    got = subprocess.run([sys.executable, "-c", _PRELOAD_CHECK], capture_output=True, text=True, timeout=600)
    assert got.returncode == 0, got.stderr
    count, new = got.stdout.split(" ", 1)
    assert int(count) >= 10 and new.strip() == "[]", got.stdout
