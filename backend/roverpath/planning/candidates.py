"""Candidate paths from the sweep (paper §2.4, §5.1 step 3, Table 1).

The paper keeps "typical candidate paths ... by eliminating similar paths" without saying how.
Here (docs/planning.md):

1. identical node sequences are one path already (the sweep numbers distinct paths), each with
   the sweep points where it is optimal — one interval of W_L, since the optimal cost is concave
   in W_L;
2. the distinct paths, ordered by W_L from the largest (shortest path) down, are grouped
   agglomeratively: the two *neighbouring* groups whose farthest members are closest
   (complete linkage) merge first, while that distance is at most ``similarity_m``; each group is
   then a contiguous W_L range, like the rows of Table 1;
3. while there are more than ``max_candidates`` groups, the closest neighbouring pair merges
   regardless of the threshold;
4. a group's representative is its member optimal over the most sweep points (ties: the one
   closest to all the others).

The distance between two paths is the symmetric Hausdorff distance of their node positions in
the x–y plane, metres: how far one strays from the other at worst. The default threshold is the
rover's overall width (track + wheel width): two paths closer than that everywhere put the
rover over largely the same ground.

Labels run A, B, C ... from the shortest candidate (largest W_L) to the most cautious.
"""

from __future__ import annotations

import string
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import directed_hausdorff

from roverpath.planning.sweep import SweepPath, SweepResult


def hausdorff_m(a_xy: NDArray[np.float64], b_xy: NDArray[np.float64]) -> float:
    """Symmetric Hausdorff distance between two point sequences ``(n, 2)``, same units
    (the readable definition; :func:`hausdorff_path_m` is the fast one the grouping uses)."""
    return max(directed_hausdorff(a_xy, b_xy)[0], directed_hausdorff(b_xy, a_xy)[0])


@nb.njit(cache=True, nogil=True)
def _directed_sq(a, b):  # type: ignore[no-untyped-def]
    """max over a of the squared distance to the nearest point of b, both ``(n, 2)`` paths.

    Early break (Taha & Hanbury 2015, "An efficient algorithm for calculating the exact
    Hausdorff distance", IEEE TPAMI 37(11)): a point of a cannot raise the maximum once some
    point of b lies closer than it, so its scan stops there. The scan of b starts where the
    previous point of a found its close point and widens both ways: along two paths that run
    side by side that is a step or two, so the cost is near linear in the path length; only a
    point that raises the maximum scans all of b."""
    best = 0.0
    m = b.shape[0]
    j0 = 0
    for i in range(a.shape[0]):
        ax = a[i, 0]
        ay = a[i, 1]
        low = np.inf
        hit = j0
        r = 0
        while low > best:  # (stop once a point of b is as close as the maximum or closer)
            inside = False
            for j in (j0 + r, j0 - r):
                if 0 <= j < m and (r > 0 or j == j0 + r):
                    inside = True
                    dx = ax - b[j, 0]
                    dy = ay - b[j, 1]
                    d = dx * dx + dy * dy
                    if d < low:
                        low = d
                        hit = j
            if not inside:
                break  # all of b seen: low is the exact nearest distance
            r += 1
        if low > best:
            best = low
        j0 = hit
    return best


def hausdorff_path_m(a_xy: NDArray[np.float64], b_xy: NDArray[np.float64]) -> float:
    """:func:`hausdorff_m` by the early-break scan of :func:`_directed_sq` (tested equal to it):
    the fast one the grouping uses."""
    a = np.ascontiguousarray(a_xy, dtype=np.float64)
    b = np.ascontiguousarray(b_xy, dtype=np.float64)
    return float(np.sqrt(max(_directed_sq(a, b), _directed_sq(b, a))))


@dataclass(frozen=True, eq=False)
class CandidateGroup:
    """One candidate: its member sweep paths and the representative simulated for it."""

    label: str
    representative: SweepPath
    members: tuple[SweepPath, ...]
    point_indices: tuple[int, ...]


class GridXY:
    """The DEM-frame x, y of cell centres, indexed like a ``(rows, cols, 2)`` array
    (``grid[rows_idx, cols_idx]`` → ``(n, 2)``) without holding one: 16 bytes a cell saved."""

    def __init__(self, rows: int, resolution_m: float) -> None:
        self.rows = rows
        self.resolution_m = resolution_m

    def __getitem__(self, key: tuple[NDArray[np.int_], NDArray[np.int_]]) -> NDArray[np.float64]:
        row, col = (np.asarray(k, dtype=np.float64) for k in key)
        d = self.resolution_m
        return np.stack([col * d, (self.rows - 1 - row) * d], axis=-1)


def label_for(index: int) -> str:
    """A, B, ..., Z, AA, AB, ..."""
    letters = string.ascii_uppercase
    out = ""
    index += 1
    while index:
        index, rem = divmod(index - 1, 26)
        out = letters[rem] + out
    return out


def group_candidates(
    sweep: SweepResult,
    node_xy_m: NDArray[np.float64] | GridXY,
    *,
    similarity_m: float,
    max_candidates: int,
) -> list[CandidateGroup]:
    """Group the sweep's distinct paths into at most ``max_candidates`` candidates.

    ``node_xy_m`` is ``(rows, cols, 2)``: the DEM-frame x, y of every cell centre (or a
    :class:`GridXY`, which computes them).
    """
    # paths in order of decreasing W_L (their point indices are contiguous and disjoint)
    paths = sorted(sweep.paths, key=lambda p: -max(p.point_indices))
    xys = [node_xy_m[p.nodes[:, 0], p.nodes[:, 1]] for p in paths]
    n = len(paths)
    memo: dict[tuple[int, int], float] = {}

    def dist(i: int, j: int) -> float:
        """Hausdorff distance of paths i and j, computed on first use (most pairs never are)."""
        if i == j:
            return 0.0
        key = (min(i, j), max(i, j))
        if key not in memo:
            memo[key] = hausdorff_path_m(xys[i], xys[j])
        return memo[key]

    groups: list[list[int]] = [[i] for i in range(n)]

    def linkage(a: list[int], b: list[int]) -> float:
        return max(dist(i, j) for i in a for j in b)

    gaps = [linkage(groups[i], groups[i + 1]) for i in range(len(groups) - 1)]
    while len(groups) > 1:
        i = int(np.argmin(gaps))
        if gaps[i] > similarity_m and len(groups) <= max_candidates:
            break
        groups[i : i + 2] = [groups[i] + groups[i + 1]]
        # only the merged group's links to its neighbours change
        gaps[i : i + 2] = []
        if i > 0:
            gaps[i - 1] = linkage(groups[i - 1], groups[i])
        if i < len(groups) - 1:
            gaps.insert(i, linkage(groups[i], groups[i + 1]))

    out = []
    for index, members in enumerate(groups):
        support = [len(paths[m].point_indices) for m in members]
        spread = [sum(dist(m, k) for k in members) for m in members]
        best = min(range(len(members)), key=lambda k: (-support[k], spread[k]))
        points = tuple(sorted(pt for m in members for pt in paths[m].point_indices))
        out.append(
            CandidateGroup(
                label=label_for(index),
                representative=paths[members[best]],
                members=tuple(paths[m] for m in members),
                point_indices=points,
            )
        )
    return out
