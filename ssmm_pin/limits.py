"""What the host allows a run: its physical memory and the share of it a run may plan to use."""

from __future__ import annotations

import os

#: A run may plan to use at most this share of the machine's memory (its time series, its
#: controllers' problems) [-]: what it needs beyond its estimate stays within the rest.
MEMORY_SHARE = 0.5


def memory_bytes() -> int:
    """The machine's physical memory [bytes]."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def memory_limit() -> float:
    """The memory a run may plan to use: :data:`MEMORY_SHARE` of :func:`memory_bytes` [bytes]."""
    return MEMORY_SHARE * memory_bytes()
