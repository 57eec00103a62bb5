"""Progress bars: tqdm on stderr, shown only on a terminal and never with ``quiet``."""
from __future__ import annotations

from typing import Iterable, TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def bar(iterable: Iterable[T] | None = None, *, total: int | None = None, desc: str = "",
        quiet: bool = False, unit: str = "it") -> tqdm:
    """A tqdm bar; ``disable=None`` hides it when stderr is not a TTY."""
    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=True if quiet else None,
                leave=False, dynamic_ncols=True)
