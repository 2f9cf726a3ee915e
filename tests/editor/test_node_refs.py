"""NodeRefs: every overlay node's (prim, curve, node) from array bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.editor.node_refs import NodeRefs

WANT = [("/a", 0, 0), ("/a", 0, 1), ("/a", 1, 0), ("/a", 1, 1), ("/a", 1, 2), ("/b", 0, 0)]


def test_refs_list_every_node_in_order_and_find_their_index():
    refs = NodeRefs(["/a", "/b"], [np.array([2, 3]), np.array([1])])
    assert list(refs) == WANT and len(refs) == 6 and refs[-1] == WANT[-1]
    assert [refs.index_of(ref) for ref in WANT] == list(range(6))
    for missing in (("/a", 0, 2), ("/a", 2, 0), ("/b", 1, 0), ("/c", 0, 0), ("/a", -1, 0)):
        assert refs.index_of(missing) is None
    assert refs.where(np.array([0, 1, 0, 0, 0, 1], bool)) == [WANT[1], WANT[5]]
    with pytest.raises(IndexError):
        refs[6]


def test_no_prims_no_nodes():
    refs = NodeRefs([], [])
    assert len(refs) == 0 and list(refs) == [] and refs.index_of(("/a", 0, 0)) is None
