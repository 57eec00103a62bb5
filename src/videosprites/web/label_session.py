"""The state of the labelling app (:mod:`videosprites.web.labeller`): the library,
``labels.jsonl``, the active-learning queue of proposed pairs (§2 of the paper)
and the pair on screen, with what the page draws for it."""
from __future__ import annotations

import functools
import logging
import threading
from pathlib import Path

import numpy as np

from .. import _store
from ..errors import VideoSpritesError
from ..library import SpriteLibrary
from ..project.learn import train
from ..similarity.active import classifier_scores, propose_from
from ..similarity.labels import SOURCES, LabelStore
from ..similarity.metric import TransitionClassifier
from ..similarity.source import feature_source
from .preview import png_bytes, preview_loop

#: Pairs proposed per round of active learning.
PROPOSALS = 10
_log = logging.getLogger(__name__)


class LabelSession:
    """What the labelling app knows: the library, the label file, the queue of
    proposed pairs and the pair on screen. Every method holds one lock, so the
    threaded server sees a consistent state; every label is on disk (fsynced)
    before the method returns."""

    def __init__(self, folder: str | Path, *, seed: int = 0):
        self.folder = Path(folder)
        self.lib = SpriteLibrary.load(self.folder / "sprites.h5", stack=False)
        self.pairs = feature_source(self.folder, self.lib)   # features.h5 or candidates.h5, as train
        self.store = LabelStore(self.folder / "labels.jsonl", n=self.lib.n)
        self.roc_path = self.folder / "out" / "roc.png"
        self.plate_png = png_bytes(self.lib.background)
        self.sprite_png = functools.lru_cache(maxsize=4096)(lambda i: png_bytes(self.lib.crop(i)))
        self.has_next = self.lib.has_next()
        self._rng = np.random.default_rng(seed)
        self._lock = threading.RLock()
        self._queue: list[tuple[int, int]] = []
        self._skipped: set[tuple[int, int]] = set()
        self._current: tuple[int, int] | None = None
        self._labels_key: tuple[int, int] | None = None
        self._clf, self._report = _load_metric(self.folder / "metric.json")

    @property
    def n(self) -> int:
        return self.lib.n

    def state(self) -> dict:
        """Label counts ``{source: {"0", "1"}}`` and ``by_class``, the pair on screen,
        ``can_undo`` and the last training report."""
        with self._lock:
            labels = self._labels()
            counts = {s: {"0": 0, "1": 0} for s in SOURCES} | labels.counts()
            by_class = {str(c): int(np.sum(labels.label == c)) for c in (0, 1)}
            return {"n": self.n, "fps": self.lib.fps, "counts": counts, "by_class": by_class,
                    "pair": None if self._current is None else self.pair_view(*self._current),
                    "can_undo": bool(np.any(labels.source == "human")), "report": self._report}

    def next_pair(self) -> dict:
        """The state with a pair to label chosen when none is on screen."""
        with self._lock:
            if self._current is None:
                self._current = self._pick()
            return self.state()

    def label(self, i: int, j: int, label: int) -> dict:
        """Store a human label (fsynced before returning), then move on."""
        with self._lock:
            self.store.append(i, j, label, "human")
            if self._current == (i, j):
                self._current = None
            return self.next_pair()

    def undo(self) -> dict:
        """Withdraw the last human label and show its pair again."""
        with self._lock:
            pair = self.store.undo()
            if pair is not None:
                if self._current is not None:
                    self._queue.insert(0, self._current)
                self._current = pair
            return self.next_pair()

    def skip(self) -> dict:
        """Leave the pair on screen unlabelled (until the app restarts)."""
        with self._lock:
            if self._current is not None:
                self._skipped.add(self._current)
                self._current = None
            return self.next_pair()

    def train(self) -> dict:
        """Retrain the classifier on all labels; new proposals come from it."""
        with self._lock:
            train(self.folder, quiet=True)
            self._clf, self._report = _load_metric(self.folder / "metric.json")
            self._queue.clear()
            return self.next_pair()

    def pair_view(self, i: int, j: int) -> dict:
        """What the page draws for transition i→j: the tiles (i, j−1) over (i+1, j),
        the machine's guess and the preview loop (:func:`preview.preview_loop`)."""
        tiles = [[self._tile(name, s) for name, s in row] for row in
                 ((("i", i), ("j−1", j - 1)), (("i+1", i + 1), ("j", j)))]
        return {"i": i, "j": j, "tiles": tiles, "guess": self.guess(i, j),
                "preview": preview_loop(self.lib, self.has_next, i, j)}

    def _tile(self, name: str, sample: int) -> dict:
        h, w = (int(v) for v in self.lib.crop_shapes[sample])
        return {"name": name, "sample": sample, "frame": int(self.lib.frame[sample]), "w": w, "h": h}

    def guess(self, i: int, j: int) -> dict:
        """What the machine thinks of transition i→j, for the person to correct:
        ``{"by", "label", "estimate"}`` with label 1, 0 or None (the rough
        estimator unsure) and ``estimate`` the label the rough estimator stored
        for the pair (None where it stored none); a person's label overrides it."""
        ii, jj = np.array([i]), np.array([j])
        labels = self._labels()
        mine = (labels.i == i) & (labels.j == j) & (labels.source == "estimate")
        stored = int(labels.label[mine][-1]) if mine.any() else None
        if self._clf is not None:
            score = classifier_scores(self.pairs, self._clf, ii, jj)[0]
            return {"by": "classifier", "label": int(score >= self._clf.threshold), "estimate": stored}
        pair = self.pairs.pair_features(ii, jj)
        s, bad = self.pairs.rough.score_pairs(pair, ii, jj)[0], self.pairs.rough.rejected_pairs(pair)[0]
        return {"by": "rough estimator", "estimate": stored, "label": 1 if s <= 1 else 0 if bad else None}

    def _labels(self):
        """``store.read()``, parsed again only when the file changed (size or mtime)."""
        try:
            st = self.store.path.stat()
            key = (st.st_size, st.st_mtime_ns)
        except FileNotFoundError:
            key = None
        if key is None or key != self._labels_key:
            self._labels_key, self._labels_cache = key, self.store.read()
        return self._labels_cache

    def _pick(self) -> tuple[int, int] | None:
        """The next proposed pair no person (or ground truth) labelled and nobody
        skipped — pairs only the rough estimator labelled stay open, so a person
        can correct it; refills the queue once."""
        labels = self._labels()
        settled = labels.source != "estimate"
        done = set(zip(labels.i[settled].tolist(), labels.j[settled].tolist())) | self._skipped
        for refill in (False, True):
            if refill:
                self._queue = self._propose(labels)
            while self._queue:
                pair = self._queue.pop(0)
                if pair not in done:
                    return pair
        return None

    def _propose(self, labels) -> list[tuple[int, int]]:
        """Active learning (§2): the candidates (in a candidates-only project, those
        of ``candidates.h5``) the classifier (before any, the rough estimator) is
        least sure of, skipped ones left out."""
        pairs = propose_from(self.pairs, labels, self._clf, k=PROPOSALS + len(self._skipped), rng=self._rng)
        return [p for p in map(tuple, pairs.tolist()) if p not in self._skipped]


def _load_metric(path: Path) -> tuple[object | None, dict | None]:
    """(classifier, training report) from ``metric.json``, or (None, None) before
    training. A damaged file only means no classifier: labelling goes on and the
    next training rewrites it. The report (coverage of the graph) is given only
    while the SHA-256 of ``transitions.h5`` recorded in it matches the file beside it."""
    if not path.is_file():
        return None, None
    try:
        doc = _store.read_json(path)
        clf = TransitionClassifier.from_json(doc)
    except (VideoSpritesError, AttributeError):
        _log.warning("%s is unreadable; proposing from the rough estimator until retrained", path)
        return None, None
    graph = path.parent / "transitions.h5"
    recorded = (doc.get("inputs") or {}).get("transitions.h5") if isinstance(doc, dict) else None
    if not graph.is_file() or recorded != _store.sha256_file(graph):
        _log.warning("%s does not describe the transitions.h5 beside it (a train was interrupted, or "
                     "the file was replaced); its report is not shown until retrained", path)
        return clf, None
    return clf, doc.get("report")
