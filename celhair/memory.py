"""How much memory one command may allocate, checked before its big allocations.

A size that cannot fit must be one clear line with the numbers, not a ``MemoryError``
traceback half way through or the kernel's OOM killer. Commands estimate what they
need from their input's counts and call :func:`require` before allocating; the CLI
turns a ``MemoryError`` that still escapes into one line (:func:`out_of_memory_line`).

The limit is the least of

- half the physical memory: what one command may take on a machine shared with other
  work;
- the memory the kernel reports available now (``MemAvailable`` in /proc/meminfo);
- the address space left under the process's ``RLIMIT_AS`` (``ulimit -v``), when set.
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


def limit_bytes() -> int:
    """What one command may allocate now (see the module's docstring)."""
    limits = [os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2]
    limits += [v for v in (_available_bytes(), _address_space_left()) if v is not None]
    return min(limits)


def require(need: int, what: str, *, file: str | None = None, prim: str | None = None, fix: str) -> None:
    """Raise CelHairError naming ``what``, the GiB it needs and the GiB available, when
    ``need`` bytes exceed :func:`limit_bytes`."""
    limit = limit_bytes()
    if need > limit:
        raise CelHairError(
            f"{what} needs {need / GIB:.3g} GiB of memory, more than the {limit / GIB:.3g} GiB available "
            "(the least of half the physical memory, the free memory and the address-space limit)",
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
