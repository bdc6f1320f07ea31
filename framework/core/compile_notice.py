"""One line on stderr when the first use of stiffcast compiles its kernels.

The 1 kHz code paths and the GMR are compiled by Numba on their first call after an install
(≈ 40 s on this machine, then loaded from the cache in well under a second). A block wrapped in
:func:`compile_notice` that runs longer than :data:`COMPILE_NOTICE_AFTER` says so, once per
process, so that a first run does not look hung.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Iterator

#: A block that takes longer than this [s] is announced as compiling (loading the cached
#: kernels and building an episode take ≈ 1 s here; compiling them ≈ 40 s).
COMPILE_NOTICE_AFTER = 3.0
_shown = threading.Event()


@contextlib.contextmanager
def compile_notice() -> Iterator[None]:
    """Print "compiling the kernels…" (once per process) if the block outlasts
    :data:`COMPILE_NOTICE_AFTER`."""

    def notice() -> None:
        if not _shown.is_set():
            _shown.set()
            print(
                "stiffcast: compiling the 1 kHz kernels (once per install, about a minute)…",
                file=sys.stderr,
                flush=True,
            )

    timer = threading.Timer(COMPILE_NOTICE_AFTER, notice)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
