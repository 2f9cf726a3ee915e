"""How much memory one command may allocate, checked before its big allocations.

A size that cannot fit must be one clear line with the numbers, not a ``MemoryError``
traceback half way through or the kernel's OOM killer. Commands estimate what they
need from their input's counts and call :func:`require` before allocating; the CLI
turns a ``MemoryError`` that still escapes into one line (:func:`out_of_memory_line`).

The limit is the least of

- half the physical memory: what one command may take on a machine shared with other
  work;
- the memory the kernel reports available now (``MemAvailable`` in /proc/meminfo);
- the address space left under the process's ``RLIMIT_AS`` (``ulimit -v``), when set;
- the memory left under the tightest cgroup limit of the process's cgroup and its
  ancestors (v2 ``memory.max``, v1 ``memory.limit_in_bytes``), when set: a container's or
  a farm slot's limit, which ``MemAvailable`` does not show and the OOM killer enforces.
  ``$CELHAIR_CGROUP_ROOT`` moves the cgroup mount (``/sys/fs/cgroup``), as for CPUs.
"""

from __future__ import annotations

import os
import resource

from celhair.errors import CelHairError

GIB = 2**30


def _available_bytes() -> int | None:
    """MemAvailable from /proc/meminfo, or None where the kernel does not report it."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _address_space_left() -> int | None:
    """Bytes left under RLIMIT_AS (its soft limit less this process's address space), or None."""
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/statm", encoding="ascii") as statm:
            used = int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        used = 0
    return max(soft - used, 0)


# A limit at or above this is "no limit" (cgroup v1 writes 2^63 rounded to a page).
_UNLIMITED = 2**60


def _read_int(path: str) -> int | None:
    """An integer file of the cgroup tree; None for "max", a missing or unreadable file."""
    try:
        with open(path, encoding="ascii") as f:
            text = f.read().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _own_cgroups() -> tuple[str | None, str | None]:
    """This process's cgroup v2 path and its v1 memory-controller path, from /proc/self/cgroup."""
    v2 = v1 = None
    try:
        with open("/proc/self/cgroup", encoding="ascii") as f:
            lines = f.read().splitlines()
    except OSError:
        return None, None
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, controllers, path = parts
        if controllers == "":
            v2 = path
        elif "memory" in controllers.split(","):
            v1 = path
    return v2, v1


def _with_ancestors(mount: str, path: str) -> list[str]:
    """The cgroup folder of ``path`` under ``mount`` and every folder above it, leaf first."""
    folders = []
    parts = [p for p in path.split("/") if p]
    for depth in range(len(parts), -1, -1):
        folders.append(os.path.join(mount, *parts[:depth]))
    return folders


def _cgroup_headroom() -> int | None:
    """Bytes left under the tightest cgroup memory limit above this process, or None."""
    root = os.environ.get("CELHAIR_CGROUP_ROOT") or "/sys/fs/cgroup"
    v2, v1 = _own_cgroups()
    folders = []
    if v2 is not None:
        folders += [(f, "memory.max", "memory.current") for f in _with_ancestors(root, v2)]
    if v1 is not None:
        folders += [
            (f, "memory.limit_in_bytes", "memory.usage_in_bytes")
            for f in _with_ancestors(os.path.join(root, "memory"), v1)
        ]
    best = None
    for folder, limit_name, usage_name in folders:
        limit = _read_int(os.path.join(folder, limit_name))
        if limit is None or limit >= _UNLIMITED:
            continue
        left = max(limit - (_read_int(os.path.join(folder, usage_name)) or 0), 0)
        best = left if best is None else min(best, left)
    return best


def limit_bytes() -> int:
    """What one command may allocate now (see the module's docstring)."""
    limits = [os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2]
    limits += [v for v in (_available_bytes(), _address_space_left(), _cgroup_headroom()) if v is not None]
    return min(limits)


def require(need: int, what: str, *, file: str | None = None, prim: str | None = None, fix: str) -> None:
    """Raise CelHairError naming ``what``, the GiB it needs and the GiB available, when
    ``need`` bytes exceed :func:`limit_bytes`."""
    limit = limit_bytes()
    if need > limit:
        raise CelHairError(
            f"{what} needs {need / GIB:.3g} GiB of memory, more than the {limit / GIB:.3g} GiB available "
            "(the least of half the physical memory, the free memory, the address-space and cgroup limits)",
            file=file,
            prim=prim,
            fix=fix,
        )


def out_of_memory_line() -> str:
    """The one line for a MemoryError no estimate caught."""
    return (
        f"ran out of memory ({limit_bytes() / GIB:.3g} GiB available); "
        "give smaller input (fewer or shorter skeletons, a coarser voxel, a lower resolution) or free memory"
    )
