"""Priority trees for prioritized replay: a binary sum tree and a wide min tree.

:class:`SumTree` stores non-negative leaf values (priorities) in one power-of-two ``float64``
array: node ``n`` has children ``2n`` and ``2n + 1`` and the leaves sit at
``[capacity, 2 * capacity)``. Drawing a leaf with probability proportional to its value is a
prefix-sum search; the whole batch of search values descends the tree together, one numpy step
per level.

:class:`MinTree` keeps the minimum over its leaves, which prioritized replay needs to normalise
importance weights by the largest one.

Both trees recompute a parent from its children instead of adding deltas along the path: a batch
with duplicate indices is safe and no rounding error builds up over millions of updates.

Speed: with a batch of 40, each numpy call costs about a microsecond whatever it computes, so
the trees are shaped to make few calls. The sum tree keeps its top :data:`TOP_LEVEL` levels
flat -- one level of at most 1024 partial sums, searched by a cumulative sum -- so an update walks
10 levels instead of 20 at a capacity of 1e6, and a search 10 instead of 20. The min tree is
64-ary and also stops at a flat level (at most 16384 nodes, whose minimum is one fast call).
"""

from __future__ import annotations

import numpy as np

__all__ = ["MinTree", "SumTree", "TOP_LEVEL"]

TOP_LEVEL = 10
"""Sum-tree level kept as the flat top: 2**10 = 1024 partial sums, whose cumulative sum (a few
microseconds) replaces the 10 levels above it in every search and every update."""


def _as_indices(indices: np.ndarray | list[int] | int, capacity: int) -> np.ndarray:
    """``indices`` as a flat int64 array, checked to lie in ``[0, capacity)``."""
    idx = np.asarray(indices)
    if idx.dtype.kind not in "iu":
        raise TypeError(f"indices must be integers, got dtype {idx.dtype}")
    idx = idx.astype(np.int64, copy=False).reshape(-1)
    # Viewed as unsigned, a negative index becomes huge: one comparison checks both ends.
    if idx.size and (idx.view(np.uint64) >= capacity).any():
        bad = idx[(idx < 0) | (idx >= capacity)]
        raise IndexError(f"indices must lie in [0, {capacity}), got {bad[:5].tolist()}")
    return idx


def _as_values(values: np.ndarray | list[float] | float, n: int, lowest: float) -> np.ndarray:
    """``values`` as float64, a scalar or shape ``(n,)``, checked to be ``>= lowest``."""
    val = np.asarray(values, dtype=np.float64)
    if val.ndim:
        val = val.reshape(-1)
        if val.size != n:
            raise ValueError(f"{n} indices but {val.size} values")
    # min() propagates NaN, and NaN >= lowest is False.
    if val.size and not val.min() >= lowest:
        raise ValueError(f"tree values must be >= {lowest} and not NaN")
    return val


def _keep_last(indices: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop all but the last occurrence of each index.

    NumPy does not promise an order for a fancy assignment with repeated indices, so the trees
    settle duplicates themselves before writing.
    """
    if indices.size < 2:
        return indices, values
    unique, first_reversed = np.unique(indices[::-1], return_index=True)
    if unique.size == indices.size:
        return indices, values
    last = indices.size - 1 - first_reversed
    return unique, (values[last] if values.ndim else values)


class SumTree:
    """Sums of non-negative leaf values, with batched proportional search.

    ``capacity`` is rounded up to a power of two; the extra leaves hold 0 and are never found.
    Nodes above the flat top level (``top_level = min(depth, TOP_LEVEL)``) are not kept.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.depth = int(capacity - 1).bit_length()  # levels below the root
        self.capacity = 1 << self.depth
        self.top_level = min(self.depth, TOP_LEVEL)
        self._steps = self.depth - self.top_level  # binary levels from the top to the leaves
        self._tree = np.zeros(2 * self.capacity, dtype=np.float64)
        self._top_first = 1 << self.top_level  # node number of the first top node
        self._top = self._tree[self._top_first : 2 * self._top_first]  # view
        # bounds[k] = sum of the first k top nodes: top node j covers [bounds[j], bounds[j+1]).
        # Filled lazily by _refresh_bounds; valid until the next write.
        self._bounds = np.zeros(self._top.size + 1, dtype=np.float64)
        self._bounds_valid = True
        # Shifts taking a leaf node to its ancestors, nearest first, up to the top: (steps, 1).
        self._shifts = np.arange(1, self._steps + 1, dtype=np.int64)[:, None]

    # --- reading ---------------------------------------------------------------------------

    def total(self) -> float:
        """Sum of all leaves (the same float the search compares against)."""
        return float(self._refresh_bounds()[-1])

    # Copies (copy.deepcopy, e.g. of a captured halt) must keep ``_top`` a view of their own
    # tree: a copied view would be a frozen copy of the top level.
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_top"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._top = self._tree[self._top_first : 2 * self._top_first]
        self._bounds_valid = False

    def _refresh_bounds(self) -> np.ndarray:
        """The cumulative sums of the top level, recomputed once after each write."""
        if not self._bounds_valid:
            np.cumsum(self._top, out=self._bounds[1:])
            self._bounds_valid = True
        return self._bounds

    def __getitem__(self, indices: np.ndarray | list[int] | int) -> np.ndarray:
        """Leaf values at ``indices`` (an integer or an integer array of any shape)."""
        idx = np.asarray(indices)
        if idx.dtype.kind not in "iu":
            raise TypeError(f"indices must be integers, got dtype {idx.dtype}")
        if idx.size and (idx.min() < 0 or idx.max() >= self.capacity):
            raise IndexError(f"indices must lie in [0, {self.capacity})")
        return self._tree[idx + self.capacity]

    @property
    def leaves(self) -> np.ndarray:
        """All ``capacity`` leaf values, a read-only view (it follows later updates)."""
        view = self._tree[self.capacity :]
        view.flags.writeable = False
        return view

    # --- writing ---------------------------------------------------------------------------

    def update(
        self,
        indices: np.ndarray | list[int] | int,
        values: np.ndarray | list[float] | float,
        *,
        check: bool = True,
    ) -> None:
        """Set leaves ``indices`` to ``values`` (finite, >= 0) and recompute their ancestors.

        Duplicate indices are allowed and the last occurrence wins; every ancestor is then
        recomputed from its two children, level by level from the leaves, so the sums are exact
        sums of the stored leaves (up to float64 rounding, never accumulated).

        ``check=False`` skips validation and the duplicate pass, for callers that pass a 1-D
        int64 array of valid indices and finite non-negative float64 values (a scalar or one per
        index). Duplicates still leave a consistent tree, but which of their values is kept is
        NumPy's choice (in practice the last): read the leaves back if it matters.
        """
        if check:
            indices = _as_indices(indices, self.capacity)
            values = _as_values(values, indices.size, 0.0)
            if values.size and not values.max() < np.inf:
                raise ValueError("tree values must be finite")
            indices, values = _keep_last(indices, values)
        if indices.size == 0:
            return
        self._bounds_valid = False
        tree = self._tree
        nodes = indices + self.capacity
        tree[nodes] = values
        # Row k holds the ancestors k + 1 levels up. A node repeated within a row is assigned
        # the same fresh sum by every copy.
        parents = nodes >> self._shifts
        lefts = parents << 1
        rights = lefts | 1
        for k in range(self._steps):
            tree[parents[k]] = tree[lefts[k]] + tree[rights[k]]

    def load_leaves(self, values: np.ndarray) -> None:
        """Replace all leaves (``values`` fills the first ones, the rest become 0); O(capacity).

        For restoring a checkpoint: builds every level with whole-array slices.
        """
        val = np.asarray(values, dtype=np.float64).reshape(-1)
        if val.size > self.capacity:
            raise ValueError(f"{val.size} values do not fit {self.capacity} leaves")
        if val.size and not (val.min() >= 0.0 and val.max() < np.inf):
            raise ValueError("tree values must be finite and >= 0")
        self._bounds_valid = False
        tree = self._tree
        tree[self.capacity :] = 0.0
        tree[self.capacity : self.capacity + val.size] = val
        for level in range(self.depth - 1, self.top_level - 1, -1):
            lo, hi = 1 << level, 2 << level
            tree[lo:hi] = tree[2 * lo : 2 * hi : 2] + tree[2 * lo + 1 : 2 * hi : 2]

    # --- searching -------------------------------------------------------------------------

    def find_prefixsum(
        self, values: np.ndarray | list[float] | float, *, check: bool = True
    ) -> np.ndarray:
        """Leaf indices ``i`` with ``prefix(i) <= value < prefix(i) + leaf(i)``, one per value.

        ``prefix(i)`` is the sum of the leaves before ``i``. A value at or past the total gives
        the last non-zero leaf, a negative one the first. Leaves holding 0 are never returned.
        Raises ``ValueError`` if the total is 0; ``check=False`` skips the test for NaN values.
        """
        query = np.asarray(values, dtype=np.float64)
        shape = query.shape
        query = query.reshape(-1)
        if check and np.isnan(query).any():
            raise ValueError("search values must not be NaN")
        bounds = self._refresh_bounds()
        if not bounds[-1] > 0.0:
            raise ValueError("the sum tree is empty (total is 0): nothing to sample")
        # The top node of each value: searching the inner bounds keeps j in [0, top size).
        j = np.searchsorted(bounds[1:-1], query, side="right")
        v = query - bounds[j]
        node = j + self._top_first
        tree = self._tree
        # Lockstep descent: at each level every value goes right iff it is past the left
        # child's sum, which is then taken off it.
        for _ in range(self._steps):
            node += node
            left = tree[node]
            go_right = v >= left
            v -= left * go_right
            node += go_right
        # A value past its subtree's sum (past the total, negative, or a few ulps over after
        # rounding) can end on a zero leaf; search those again with guards.
        found = tree[node]
        if not found.all():
            stray = found <= 0.0
            node[stray] = self._find_guarded(query[stray])
        return (node - self.capacity).reshape(shape)

    def _find_guarded(self, query: np.ndarray) -> np.ndarray:
        """The search with guards: start in a non-zero top node, never step into a zero subtree.

        Expects fresh ``self._bounds`` with a positive total, as :meth:`find_prefixsum` leaves.
        """
        bounds = self._bounds
        v = np.maximum(query, 0.0)
        j = np.searchsorted(bounds[1:], v, side="right")  # bounds[j] <= v < bounds[j + 1]
        last_nonzero = int(np.searchsorted(bounds[1:], bounds[-1], side="left"))
        j = np.minimum(j, last_nonzero)  # v at or past the total
        v = v - bounds[j]
        node = j + self._top_first
        tree = self._tree
        for _ in range(self._steps):
            node += node
            left = tree[node]
            right = tree[node + 1]
            go_right = (right > 0.0) & ((v >= left) | (left <= 0.0))
            v = v - left * go_right
            node += go_right
        return node


class MinTree:
    """Minimum over leaf values, in a 64-ary tree; empty leaves hold ``+inf``.

    Level 0 holds the leaves; a node of level ``k + 1`` holds the minimum of 64 nodes of level
    ``k``. Every level is padded with ``inf`` to a multiple of 64 so it reshapes into rows of 64.
    Levels stop at the first one of at most :attr:`TOP_SIZE` nodes (1e6 leaves: 1 level above).
    """

    FANOUT_BITS = 6
    FANOUT = 1 << FANOUT_BITS  # 64 children per node: one 512-byte row each
    TOP_SIZE = 16384  # numpy's min over 16384 float64 takes about as long as one small call

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        f = self.FANOUT
        self._levels: list[np.ndarray] = []
        n = self.capacity
        while True:
            padded = -(-n // f) * f
            self._levels.append(np.full(padded, np.inf))
            if n <= self.TOP_SIZE:
                break
            n = padded // f
        self._rows = [level.reshape(-1, f) for level in self._levels]

    def __getstate__(self) -> dict:  # ``_rows`` are views of ``_levels``: rebuilt in a copy
        state = self.__dict__.copy()
        del state["_rows"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._rows = [level.reshape(-1, self.FANOUT) for level in self._levels]

    def min(self) -> float:
        """Minimum over all leaves (``inf`` if every leaf is empty)."""
        return float(self._levels[-1].min())

    def __getitem__(self, indices: np.ndarray | list[int] | int) -> np.ndarray:
        """Leaf values at ``indices``."""
        idx = np.asarray(indices)
        if idx.size and (idx.min() < 0 or idx.max() >= self.capacity):
            raise IndexError(f"indices must lie in [0, {self.capacity})")
        return self._levels[0][idx]

    def update(
        self,
        indices: np.ndarray | list[int] | int,
        values: np.ndarray | list[float] | float,
        *,
        check: bool = True,
    ) -> None:
        """Set leaves ``indices`` to ``values`` (``inf`` empties a leaf); last duplicate wins.

        ``check=False`` skips validation and the duplicate pass (see :meth:`SumTree.update`;
        here NaN is the only invalid value).
        """
        if check:
            indices = _as_indices(indices, self.capacity)
            values = _as_values(values, indices.size, -np.inf)
            indices, values = _keep_last(indices, values)
        if indices.size == 0:
            return
        self._levels[0][indices] = values
        node = indices
        for rows, upper in zip(self._rows[:-1], self._levels[1:], strict=True):
            node = node >> self.FANOUT_BITS
            upper[node] = rows[node].min(axis=1)

    def load_leaves(self, values: np.ndarray) -> None:
        """Replace all leaves (``values`` fills the first ones, the rest become ``inf``)."""
        val = np.asarray(values, dtype=np.float64).reshape(-1)
        if val.size > self.capacity:
            raise ValueError(f"{val.size} values do not fit {self.capacity} leaves")
        if np.isnan(val).any():
            raise ValueError("min tree values must not be NaN")
        self._levels[0][:] = np.inf
        self._levels[0][: val.size] = val
        for rows, upper in zip(self._rows[:-1], self._levels[1:], strict=True):
            upper[: rows.shape[0]] = rows.min(axis=1)
