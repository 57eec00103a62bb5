"""The types and limits of the ``vsprite`` options: every number an option
takes is checked here, at the boundary (whole or real, finite, within a range
that keeps the work bounded; docs/how-it-works.md, "Bad input, full disks and
hostile requests"). A bad value is an argparse error: one line, exit code 2."""
from __future__ import annotations

import argparse
import math
from typing import Callable

from .errors import ParameterError

MAX_SEED = 2 ** 32 - 1
MAX_FRAMES = 100_000          # synth / steer output frames (~55 min at 30 fps)
MAX_SIDE = 8192               # px of a canvas side
MAX_FPS = 1000.0


def whole(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: a whole number in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be a whole number in {lo}..{hi}, got {text[:40]!r}")
        return value
    parse.bounds = ("whole", lo, hi, False, False)
    return parse


def real(lo: float, hi: float, *, low_open: bool = False, high_open: bool = False) -> Callable[[str], float]:
    """argparse type: a finite number in [lo, hi] (``low_open``/``high_open``: excluding the end)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        above = value > lo if low_open else value >= lo
        below = value < hi if high_open else value <= hi
        if not (math.isfinite(value) and above and below):
            ends = f"{'(' if low_open else '['}{lo:g}, {hi:g}{')' if high_open else ']'}"
            raise argparse.ArgumentTypeError(f"must be a finite number in {ends}, got {text[:40]!r}")
        return value
    parse.bounds = ("real", lo, hi, low_open, high_open)
    return parse


SEED = whole(0, MAX_SEED)
PORT = whole(0, 65535)
FPS = real(0, MAX_FPS, low_open=True)


def parse_size(text: str, *, name: str = "--size") -> tuple[int, int]:
    """'WxH' → (W, H); raises ParameterError naming the option."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ParameterError(f"{name} must be WxH (two whole numbers), got {text[:40]!r}") from None
    if not (2 <= w <= MAX_SIDE and 2 <= h <= MAX_SIDE):
        raise ParameterError(f"{name} sides must be 2..{MAX_SIDE} px, got {text[:40]!r}")
    return w, h


def numbers(text: str | None, *, name: str, count: int, form: str) -> tuple | None:
    """'a,b,...' → tuple of ``count`` floats (None stays None); ParameterError naming the option."""
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) and abs(v) <= 1e6 for v in values):
        raise ParameterError(f"{name} must be {form} ({count} finite numbers), got {text[:60]!r}")
    return values
