"""The (prim path, curve, node) reference of every node the overlay draws, held as
arrays: rebuilt at every edit without a Python tuple per node (the full-head groom
has 14,400 nodes), read as tuples where one node is picked."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np


class NodeRefs(Sequence):
    """Nodes in prim order, then curve, then node; ``refs[i]`` is a Session NodeRef."""

    def __init__(self, paths: Sequence[str], counts: Sequence[np.ndarray]) -> None:
        self.paths = list(paths)
        self._prim_index = {path: i for i, path in enumerate(self.paths)}
        per_prim = np.array([len(c) for c in counts], dtype=np.int64)
        self._counts = np.concatenate([np.asarray(c, np.int64) for c in counts] or [np.zeros(0, np.int64)])
        self._prim_first_curve = np.concatenate([[0], np.cumsum(per_prim)])
        self._curve_start = np.concatenate([[0], np.cumsum(self._counts)])
        prim_of_curve = np.repeat(np.arange(len(per_prim)), per_prim)
        local_curve = np.arange(len(self._counts)) - self._prim_first_curve[prim_of_curve]
        self.prim = np.repeat(prim_of_curve, self._counts)
        self.curve = np.repeat(local_curve, self._counts)
        self.node = np.arange(int(self._curve_start[-1])) - np.repeat(self._curve_start[:-1], self._counts)

    def __len__(self) -> int:
        return len(self.node)

    def __getitem__(self, i: int) -> tuple[str, int, int]:
        i = range(len(self))[i]  # an IndexError past the end, negative indices as for lists
        return self.paths[self.prim[i]], int(self.curve[i]), int(self.node[i])

    def __iter__(self) -> Iterator[tuple[str, int, int]]:
        return (self[i] for i in range(len(self)))

    def index_of(self, ref: tuple[str, int, int]) -> int | None:
        """The index of ``ref``, None when no such node is drawn."""
        path, curve, node = ref
        p = self._prim_index.get(path)
        if p is None or not 0 <= curve < self._prim_first_curve[p + 1] - self._prim_first_curve[p]:
            return None
        g = int(self._prim_first_curve[p]) + curve
        return int(self._curve_start[g]) + node if 0 <= node < self._counts[g] else None

    def where(self, mask: np.ndarray) -> list[tuple[str, int, int]]:
        """The refs of the nodes where ``mask`` (N,) is true."""
        return [self[int(i)] for i in np.flatnonzero(mask)]
