"""Seeded mutations of real input files: every mutant is a pure function of its
seed, so a failing seed reproduces exactly.

Byte mutations (any file): truncate, flip bytes, insert or delete a run, overwrite
a 32-bit word with an absurd count. JSON mutations (glTF/VRM, sidecars, session
metadata): change a value's type, drop a key, duplicate a list element, set an
absurd number, make a node its own or its ancestor's child (cycles), nest deeply.
"""

from __future__ import annotations

import copy
import json
import random
import struct

ABSURD_INTS = (0, 1, 2**31 - 1, 2**32 - 1, 2**16 - 1, 10**9, 3)
ABSURD_NUMBERS = (0, -1, 1e308, -1e308, 3e38, 1e-30, float("nan"), float("inf"), 2**63)


def mutate_bytes(data: bytes, rng: random.Random) -> bytes:
    """One or two byte-level mutations."""
    out = bytearray(data)
    for _ in range(rng.choice((1, 1, 2))):
        op = rng.randrange(5)
        if not out:
            return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        if op == 0:  # truncate
            del out[rng.randrange(len(out)) :]
        elif op == 1:  # flip a few bytes
            for _ in range(rng.randrange(1, 9)):
                out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
        elif op == 2:  # insert a run of random bytes
            at = rng.randrange(len(out) + 1)
            out[at:at] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 32)))
        elif op == 3:  # delete a run
            at = rng.randrange(len(out))
            del out[at : at + rng.randrange(1, 64)]
        elif len(out) >= 4:  # an absurd count in a 32-bit word (headers are word aligned)
            at = 4 * rng.randrange(max(1, min(len(out), 256) // 4))
            out[at : at + 4] = struct.pack("<I", rng.choice(ABSURD_INTS))
    return bytes(out)


def _paths(value, prefix=()):
    """Every (path, value) in a JSON tree (bounded: the first 4000)."""
    stack, found = [(prefix, value)], []
    while stack and len(found) < 4000:
        path, v = stack.pop()
        found.append((path, v))
        if isinstance(v, dict):
            stack.extend((path + (k,), c) for k, c in v.items())
        elif isinstance(v, list):
            stack.extend((path + (i,), c) for i, c in enumerate(v))
    return found


def _set(doc, path, value):
    if not path:
        return value
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    parent[path[-1]] = value
    return doc


def _other_type(value, rng: random.Random):
    choices = [None, "x", "12", 1.5, -3, True, [], {}, [1, 2, 3], {"a": 1}, rng.choice(ABSURD_NUMBERS)]
    if isinstance(value, list) and value:
        choices.append(value[: rng.randrange(len(value))])  # fewer items
        choices.append(value + value)  # more items
    return rng.choice(choices)


def mutate_json(doc, rng: random.Random):
    """One or two structural mutations of a parsed JSON document (a deep copy)."""
    doc = copy.deepcopy(doc)
    for _ in range(rng.choice((1, 1, 2))):
        paths = _paths(doc)
        path, value = rng.choice(paths)
        op = rng.randrange(6)
        if op == 0:
            doc = _set(doc, path, _other_type(value, rng))
        elif op == 1 and path:  # drop the key or element
            parent = doc
            for key in path[:-1]:
                parent = parent[key]
            del parent[path[-1]]
        elif op == 2 and isinstance(value, list) and value:
            value.insert(rng.randrange(len(value) + 1), rng.choice(value))  # shared: mutants may nest deep
        elif op == 3 and isinstance(value, int | float) and not isinstance(value, bool):
            doc = _set(doc, path, rng.choice(ABSURD_NUMBERS + ABSURD_INTS))
        elif op == 4 and isinstance(doc, dict) and isinstance(doc.get("nodes"), list) and doc["nodes"]:
            nodes = doc["nodes"]  # a cycle: a node becomes the child of itself or a descendant
            a = rng.randrange(len(nodes))
            if isinstance(nodes[a], dict):
                kids = nodes[a].get("children") or []
                b = rng.choice(kids) if kids and isinstance(kids[0], int) and rng.random() < 0.5 else a
                if isinstance(b, int) and 0 <= b < len(nodes) and isinstance(nodes[b], dict):
                    nodes[b]["children"] = [*(nodes[b].get("children") or []), a]
        elif op == 5:
            doc = _set(doc, path, _nest(rng.choice((10, 1000, 100_000))))
    return doc


def _nest(depth: int):
    value: list = []
    for _ in range(depth):
        value = [value]
    return value


def dump_json(doc) -> bytes:
    """JSON text, non-finite numbers written as the NaN/Infinity tokens Python emits."""
    try:
        return json.dumps(doc).encode()
    except RecursionError:  # deep nesting: write it out without recursion
        return _deep_text(doc).encode()


def _deep_text(doc) -> str:
    """json.dumps without recursion (for mutants nested past the recursion limit)."""
    out, stack = [], [doc]
    while stack:
        item = stack.pop()
        if isinstance(item, str) and item.startswith("\0"):
            out.append(item[1:])
        elif isinstance(item, list):
            stack.append("\0]")
            for i, v in enumerate(reversed(item)):
                stack.append(v)
                if i < len(item) - 1:
                    stack.append("\0,")
            stack.append("\0[")
        elif isinstance(item, dict):
            stack.append("\0}")
            entries = list(item.items())
            for i, (k, v) in enumerate(reversed(entries)):
                stack.append(v)
                stack.append("\0" + json.dumps(str(k)) + ":")
                if i < len(entries) - 1:
                    stack.append("\0,")
            stack.append("\0{")
        else:
            out.append(json.dumps(item))
    return "".join(out)


def glb(document_bytes: bytes) -> bytes:
    """A glTF binary around JSON bytes (as the VRM container is)."""
    text = document_bytes + b" " * (-len(document_bytes) % 4)
    chunk = struct.pack("<II", len(text), 0x4E4F534A) + text
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunk)) + chunk
