"""The path files of ``vsprite path`` (§3 of the paper): a JSON file, an SVG
file's one ``<polyline>``/``<polygon>``/``<path>`` (straight segments only) or an
inline string of ``x,y`` pairs, read into a :class:`~videosprites.motion.path.Path`.
Coordinates are screen pixels (x, y), y down."""
from __future__ import annotations

import json
import pathlib
import re
import xml.etree.ElementTree as ET

import numpy as np

from ..errors import InputError, ParameterError
from .path import Path, make_path


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def parse_inline(text: str) -> np.ndarray:
    """``"100,100 500,100 500,400"`` → (M, 2) float64 points."""
    pairs = text.replace(";", " ").split()
    try:
        pts = [[float(v) for v in pair.split(",")] for pair in pairs]
    except ValueError:
        pts = []
    if not pts or any(len(p) != 2 for p in pts):
        raise ParameterError(f"--path must be a file or points like \"100,100 500,100 500,400\", "
                             f"got {text!r}")
    return np.array(pts, np.float64)


def read_json_path(file: pathlib.Path) -> tuple[np.ndarray, tuple | None]:
    """``{"canvas": [W, H], "points": [[x, y], ...]}`` → (points, canvas or None)."""
    try:
        doc = json.loads(file.read_text())
        pts = np.array(doc["points"], dtype=np.float64)
        canvas = tuple(float(v) for v in doc["canvas"]) if "canvas" in doc else None
    except (RecursionError, KeyError, TypeError, ValueError) as exc:  # ValueError: bad JSON, UTF-8
        raise InputError(f"{file} is not a path JSON file ({type(exc).__name__}: {exc}); write "
                         '{"canvas": [W, H], "points": [[x, y], ...]}') from None
    if pts.ndim != 2 or pts.shape[1] != 2 or (canvas is not None and len(canvas) != 2):
        raise InputError(f"{file}: points must be [[x, y], ...] and canvas [W, H]")
    return pts, canvas


def svg_path_points(d: str) -> np.ndarray:
    """Vertices of an SVG path ``d`` string made of M/L/H/V/Z commands (absolute
    upper case or relative lower case), one subpath. Curves are refused.

    Returns (M, 2) float64.
    """
    tokens = re.findall(rf"[A-Za-z]|{_NUMBER}", d)
    leftover = re.sub(rf"[A-Za-z]|{_NUMBER}|[\s,]", "", d)
    if leftover:
        raise InputError(f"SVG path data has unreadable characters {leftover[:10]!r}")
    pts: list[list[float]] = []
    cmd, i = "", 0
    while i < len(tokens):
        if tokens[i].isalpha():
            cmd, i = tokens[i], i + 1
            _check_command(cmd, started=bool(pts))
            if cmd in "Zz" and pts:
                pts.append(list(pts[0]))
            continue
        i = _svg_segment(cmd, tokens, i, pts)
        cmd = {"M": "L", "m": "l"}.get(cmd, cmd)  # pairs after a moveto are linetos
    return np.array(pts, np.float64)


def _check_command(cmd: str, *, started: bool) -> None:
    if cmd.upper() in "CSQTA":
        raise InputError(f"SVG path command {cmd!r} draws a curve; only straight segments "
                         "(M, L, H, V, Z) are supported — convert curves to line segments")
    if cmd.upper() not in "MLHVZ":
        raise InputError(f"SVG path command {cmd!r} is not known; use M, L, H, V, Z")
    if cmd in "Mm" and started:
        raise InputError("SVG path has more than one subpath (a second M); draw one continuous line")


def _svg_segment(cmd: str, tokens: list[str], i: int, pts: list[list[float]]) -> int:
    """Append the point of one M/L/H/V segment starting at ``tokens[i]``; return the next index."""
    take = 2 if cmd.upper() in "ML" else 1
    if not cmd or cmd in "Zz" or i + take > len(tokens) or any(t.isalpha() for t in tokens[i:i + take]):
        raise InputError(f"SVG path data is malformed near {' '.join(tokens[max(i - 1, 0):i + 3])!r}")
    vals = [float(t) for t in tokens[i:i + take]]
    x, y = pts[-1] if pts else (0.0, 0.0)
    rel = cmd.islower()
    if cmd.upper() == "H":
        x = x + vals[0] if rel else vals[0]
    elif cmd.upper() == "V":
        y = y + vals[0] if rel else vals[0]
    else:
        x, y = (x + vals[0], y + vals[1]) if rel else vals
    pts.append([x, y])
    return i + take


_SHAPES = ("polyline", "polygon", "path")


def read_svg_path(file: pathlib.Path) -> tuple[np.ndarray, tuple | None]:
    """The one ``<polyline>``, ``<polygon>`` or ``<path>`` of an SVG file →
    (points, canvas from viewBox or width/height, or None)."""
    try:
        root = ET.parse(file).getroot()
    except (ET.ParseError, UnicodeDecodeError) as exc:
        raise InputError(f"{file} is not a readable SVG file ({exc})") from None
    shapes = [e for e in root.iter() if e.tag.rsplit("}", 1)[-1] in _SHAPES]
    if len(shapes) != 1:
        raise InputError(f"{file} has {len(shapes)} <polyline>/<polygon>/<path> elements; "
                         "keep exactly one")
    if any("transform" in e.attrib for e in root.iter()):
        raise InputError(f"{file} uses a transform; apply it to the coordinates first "
                         "(e.g. Inkscape: Object to Path) ")
    shape = shapes[0]
    kind = shape.tag.rsplit("}", 1)[-1]
    if kind == "path":
        pts = svg_path_points(shape.get("d", ""))
    else:
        pts = _svg_points_attr(file, shape.get("points", ""))
        if kind == "polygon" and len(pts):
            pts = np.vstack([pts, pts[:1]])
    origin, canvas = _svg_canvas(root)
    return pts - origin, canvas


def _svg_points_attr(file: pathlib.Path, text: str) -> np.ndarray:
    vals = re.findall(_NUMBER, text)
    if len(vals) % 2 or re.sub(rf"{_NUMBER}|[\s,]", "", text):
        raise InputError(f"{file}: the points attribute must be x,y pairs, got {text[:40]!r}")
    return np.array(vals, np.float64).reshape(-1, 2)


def _svg_canvas(root: ET.Element) -> tuple[np.ndarray, tuple | None]:
    """(viewBox origin (2,), (W, H) or None) of an <svg> root."""
    box = re.findall(_NUMBER, root.get("viewBox", ""))
    if len(box) == 4:
        vals = [float(v) for v in box]
        return np.array(vals[:2]), (vals[2], vals[3])
    size = [re.fullmatch(rf"({_NUMBER})(px)?", root.get(k, "").strip()) for k in ("width", "height")]
    canvas = tuple(float(m.group(1)) for m in size) if all(size) else None
    return np.zeros(2), canvas


def load_path(spec: str | pathlib.Path, *, canvas: tuple[int, int]) -> Path:
    """A :class:`Path` from a ``.json`` or ``.svg`` file or an inline string of
    ``x,y`` pairs. ``canvas`` (width, height) is used when the input gives none
    (the source video's size by default).

    Examples
    --------
    >>> load_path("100,100 500,100 500,400", canvas=(640, 480)).n_segments
    2
    """
    file = pathlib.Path(spec)
    suffix = file.suffix.lower()
    if suffix in (".json", ".svg"):
        if not file.is_file():
            raise InputError(f"path file {file} does not exist")
        pts, given = (read_json_path if suffix == ".json" else read_svg_path)(file)
        return make_path(pts, given or canvas)
    if file.is_file():
        raise InputError(f"path file {file} must end in .json or .svg")
    return make_path(parse_inline(str(spec)), canvas)
