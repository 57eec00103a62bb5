"""The options of :func:`videosprites.extraction.extract.extract`, checked against the video."""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .plate import KEYS
from ..errors import InputError, ParameterError
from ..video import VideoInfo


@dataclass(frozen=True)
class Options:
    """Validated extraction options (see :func:`extract`)."""

    background: str | None
    key: tuple[int, int, int] | None
    threshold: float | None
    pick: tuple[float, float] | None
    ignore: tuple[int, int, int, int] | None
    canvas: int
    feather: int
    plate_frames: int
    keep_flagged: bool = False


def _check_key(key: str | None) -> tuple[int, int, int] | None:
    if key is None:
        return None
    if key in KEYS:
        return KEYS[key]
    if re.fullmatch(r"#[0-9a-fA-F]{6}", str(key)):
        return tuple(int(key[i:i + 2], 16) for i in (1, 3, 5))
    raise ParameterError(f"--key must be blue, green or #rrggbb, got {key!r}")


def _check_ignore(ignore, info: VideoInfo) -> tuple[int, int, int, int] | None:
    if ignore is None:
        return None
    try:
        x0, y0, x1, y1 = (int(v) for v in ignore)
    except (TypeError, ValueError):
        raise ParameterError(f"--ignore must be x0,y0,x1,y1 (four integers), got {ignore!r}") from None
    w, h = info.width, info.height
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise ParameterError(f"--ignore {x0},{y0},{x1},{y1} must satisfy 0 ≤ x0 < x1 ≤ {w} and "
                             f"0 ≤ y0 < y1 ≤ {h} (the frame is {w}×{h})")
    if (x1 - x0) * (y1 - y0) == w * h:
        raise ParameterError("--ignore covers the whole frame: give a smaller region")
    return x0, y0, x1, y1


def _check_pick(pick, info: VideoInfo, ignore) -> tuple[float, float] | None:
    if pick is None:
        return None
    try:
        x, y = (float(v) for v in pick)
    except (TypeError, ValueError):
        raise ParameterError(f"--pick must be X,Y (two numbers), got {pick!r}") from None
    if not (0 <= x < info.width and 0 <= y < info.height):
        raise ParameterError(f"--pick {x:g},{y:g} is outside the {info.width}×{info.height} frame")
    if ignore and ignore[0] <= x < ignore[2] and ignore[1] <= y < ignore[3]:
        raise ParameterError(f"--pick {x:g},{y:g} lies inside the --ignore region")
    return x, y


def check_options(info: VideoInfo, *, background=None, key=None, threshold=None, pick=None,
                  ignore=None, canvas=64, feather=3, plate_frames=60, keep_flagged=False) -> Options:
    """Validate the options of :func:`extract` against the video; raise
    ParameterError / InputError naming the option, the rule and the fix."""
    if background is not None and key is not None:
        raise ParameterError("give either --background or --key, not both")
    if background not in (None, "median") and not Path(background).is_file():
        raise InputError(f"background plate {background} does not exist: give an image file or 'median'")
    if threshold is not None and not (isinstance(threshold, (int, float)) and 0 < threshold < 255):
        raise ParameterError(f"--threshold must be a number between 0 and 255, got {threshold!r}")
    if not (isinstance(canvas, int) and 8 <= canvas <= 1024):
        raise ParameterError(f"--canvas must be an integer from 8 to 1024, got {canvas!r}")
    if not (isinstance(feather, int) and 1 <= feather <= 32):
        raise ParameterError(f"feather must be an integer from 1 to 32 px, got {feather!r}")
    if not (isinstance(plate_frames, int) and plate_frames >= 3):
        raise ParameterError(f"plate_frames must be an integer ≥ 3, got {plate_frames!r}")
    ignore = _check_ignore(ignore, info)
    return Options(background=background, key=_check_key(key), threshold=threshold,
                   pick=_check_pick(pick, info, ignore), ignore=ignore, canvas=canvas,
                   feather=feather, plate_frames=plate_frames, keep_flagged=bool(keep_flagged))
