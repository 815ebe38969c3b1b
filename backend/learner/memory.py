"""Freed tensor memory stays in the process for the next update instead of going back to the kernel.

glibc hands out blocks above its mmap threshold (128 KiB at first, then as large as the largest
block freed) as fresh pages, and gives the top of its heap back once more than twice that is
free. A 512 x 256 float32 activation is 512 KiB and an update allocates and frees dozens, so
every update page-faulted on memory it had freed a moment before: 232 minor faults per SAC update
at the paper's sizes with glibc's defaults, 6 with these thresholds
(``tests/learner/test_memory.py``). Blocks above ``MMAP_THRESHOLD`` (the replay buffer,
checkpoints) are still mapped and unmapped as before.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import sys

log = logging.getLogger(__name__)

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 * 2**20
"""glibc's largest allowed mmap threshold on 64-bit systems."""
TRIM_THRESHOLD = 256 * 2**20
"""Free memory at the heap's top kept for reuse before glibc returns it."""


@functools.cache
def keep_freed_memory() -> bool:
    """Raise glibc's thresholds for this process (once); False where the C library is not glibc."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        # The process's own symbols: the C library it already runs on, found without the
        # ldconfig subprocess that ctypes.util.find_library starts.
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # musl has no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    if not ok:
        log.warning("mallopt refused the allocator thresholds; training runs with glibc's defaults")
    return ok
