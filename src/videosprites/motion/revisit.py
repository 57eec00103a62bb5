"""Recently shown samples as search state: a cost for showing again a sample
shown in the last W output frames (issue 11), so neither beam search (§3) nor
steering (§4) settles into a cycle of real footage replayed over and over.

Eq. (1) and eq. (2) are Markov in the last sample, so a cycle of k frames
through transitions of low T is as cheap the fourth time as the first; a viewer
sees it at once. The paper leaves this open; we add, per output frame k,

    R(k) = ρ · [i_k ∈ {i_{k−W}, …, i_{k−1}}]

with ρ in units of τ (:data:`REVISIT_COST_TAU`) and W the frames of
:data:`videosprites.motion.quality.REVISIT_SECONDS` — the same definition as the
``revisit_share`` measure. In the beam search each partial sequence carries its
last W samples as a ring (column k mod W holds i_k); in a steering session the
controller keeps one ring and a count per sample.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Default ρ, the cost of a revisit per output frame, in units of τ: three
#: jumps, so leaving a cycle for new footage is always cheaper than replaying
#: it. Chosen on the mouse (docs/how-it-works.md, "Revisits"): at 6τ the maze
#: and the 8-direction steering check show no revisit at all, at 3τ steering
#: still replays 5 % of its frames.
REVISIT_COST_TAU = 6.0
#: ρ of path synthesis (``vsprite path``), lower than steering's: the path
#: term d² is the user's constraint and must win over variety. On the 500-sample
#: synthetic fish a 420-frame rectangle is followed to 0.29 body lengths at 3τ
#: and only to 0.97 at 6τ (both replay ~12–20 % within 5 s: the library is
#: small); on the mouse maze both give 0 revisits and 0.05 body lengths, while
#: steering at 3τ replays 11 % of its frames (6τ: 0 %).
PATH_REVISIT_COST_TAU = 3.0


@njit(cache=True, parallel=True)
def revisited(history: np.ndarray, beam_of: np.ndarray, sample: np.ndarray) -> np.ndarray:
    """(n,) bool: ``sample[q]`` is among the recent samples ``history[beam_of[q]]``.

    history : (B, W) int32, −1 for empty slots; beam_of : (n,) int32 parent row;
    sample : (n,) int32 candidate sample.
    """
    out = np.zeros(sample.shape[0], np.bool_)
    for q in prange(sample.shape[0]):
        row, s = beam_of[q], sample[q]
        for c in range(history.shape[1]):
            if history[row, c] == s:
                out[q] = True
                break
    return out


def revisited_numpy(history: np.ndarray, beam_of: np.ndarray, sample: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`revisited`."""
    return (history[beam_of] == np.asarray(sample)[:, None]).any(axis=1)


def seed_history(sample: np.ndarray, window: int) -> np.ndarray:
    """(B, W) int32 ring of seeds showing ``sample`` (B,) at frame 0 (column 0)."""
    out = np.full((sample.shape[0], max(window, 1)), -1, np.int32)
    out[:, 0] = sample
    return out


def advance_history(history: np.ndarray, beam_of: np.ndarray, sample: np.ndarray, step: int) -> np.ndarray:
    """(n, W) int32 rings of the children: the parent's ring with column
    ``step`` mod W overwritten by the child's ``sample`` (n,)."""
    out = history[beam_of]
    out[:, step % history.shape[1]] = sample
    return out


class RecentSamples:
    """The last ``window`` samples of one sequence (for a steering session):
    a ring plus a count per sample, so a membership test is one lookup.

    Parameters
    ----------
    n : number of samples N; window : W frames remembered (0: nothing).
    """

    def __init__(self, n: int, window: int):
        self.count = np.zeros(n, np.int32)
        self.ring = np.full(max(int(window), 0), -1, np.int64)
        self.at = 0

    def push(self, sample: int) -> None:
        """Remember ``sample`` as the newest frame, forgetting the oldest."""
        if self.ring.shape[0] == 0:
            return
        old = self.ring[self.at]
        if old >= 0:
            self.count[old] -= 1
        self.ring[self.at] = sample
        self.count[sample] += 1
        self.at = (self.at + 1) % self.ring.shape[0]

    def shown(self, samples: np.ndarray) -> np.ndarray:
        """(m,) bool: each of ``samples`` is among the remembered ones."""
        return self.count[np.asarray(samples, np.int64)] > 0
