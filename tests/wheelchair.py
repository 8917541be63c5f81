"""The public wheelchair-propulsion recording (Apache-2.0, in ../shared/data): each hand's pose.

A hand's pose comes from its three-marker cluster (GloveR1..3, GloveL1..3): the position is the
markers' mean, the orientation the frame built from them (x along marker 1 -> 2, z normal to
the three). A frame where any marker of the cluster is missing has a NaN pose. Strokes are
counted independently of the library, by the peaks of the hand's forward coordinate.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import find_peaks

from rpdmp.rotations import quaternion_from_matrix

DATA = Path(
    os.environ.get("RPDMP_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
PATH = DATA / "wheelchair-propulsion" / "propulsion.npz"


@dataclass
class Hand:
    t: np.ndarray
    position: np.ndarray  # (T, 3) m, NaN where a marker is missing
    orientation: np.ndarray  # (T, 4) w, x, y, z, NaN likewise
    missing_runs: list[tuple[int, int]]  # [i, j) of frames with a marker missing


def hand(side: str) -> Hand:
    """The pose of the right ("R") or left ("L") hand."""
    d = np.load(PATH)
    points, labels = d["points"], [str(x) for x in d["labels"]]
    t = np.arange(points.shape[0]) / float(d["rate_hz"])
    m = np.stack([points[:, labels.index(f"Glove{side}{i}")] for i in (1, 2, 3)], axis=1)
    pos = m.mean(axis=1)
    x = m[:, 1] - m[:, 0]
    z = np.cross(x, m[:, 2] - m[:, 0])
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    r = np.stack([x, np.cross(z, x), z], axis=2)
    seen = np.all(np.isfinite(m.reshape(t.size, -1)), axis=1)
    q = np.full((t.size, 4), np.nan)
    q[seen] = quaternion_from_matrix(r[seen])
    q[seen] *= np.where(q[seen][:, :1] < 0, -1.0, 1.0)
    pos[~seen] = np.nan
    d_ = np.diff(np.concatenate([[0], (~seen).astype(int), [0]]))
    runs = list(zip(np.flatnonzero(d_ == 1), np.flatnonzero(d_ == -1), strict=True))
    return Hand(t, pos, q, [(int(a), int(b)) for a, b in runs])


def strokes(t: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Times of the strokes: peaks of the coordinate that moves most (one per push)."""
    c = position[:, int(np.argmax(np.nanstd(position, axis=0)))]
    ok = np.isfinite(c)
    c = np.interp(t, t[ok], c[ok])
    rate = 1.0 / float(np.median(np.diff(t)))
    peaks, _ = find_peaks(c, distance=int(0.3 * rate), prominence=0.25 * float(np.ptp(c)))
    return t[peaks]
