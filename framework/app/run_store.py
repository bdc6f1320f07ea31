"""Atomic run folders: ``runs/<name>-<timestamp>/`` appears complete or not at all.

A run is written into a hidden temporary folder beside its final place and renamed when it
succeeds (``os.rename`` is atomic on one filesystem). An exception — or Ctrl-C — removes the
temporary folder, so an interrupted run leaves nothing half-written. Names never collide: a
second run in the same second gets a ``-2`` suffix, so a re-run never overwrites an earlier one.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path


class RunStore:
    """The folder holding every run (``outputs.root`` of the config, ``runs/`` by default)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def _final_path(self, name: str, now: dt.datetime) -> Path:
        stem = f"{name}-{now:%Y%m%d-%H%M%S}"
        candidate = self.root / stem
        n = 2
        while candidate.exists():
            candidate = self.root / f"{stem}-{n}"
            n += 1
        return candidate

    @contextlib.contextmanager
    def new_run(self, name: str) -> Iterator[Path]:
        """Yield an empty temporary folder; on success it is renamed to its final name.

        After the ``with`` block the final path is available as ``store.last_run``.
        """
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{name}-", dir=self.root))
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        final = self._final_path(name, dt.datetime.now())
        os.rename(tmp, final)
        self.last_run = final

    last_run: Path | None = None

    def new_folder(self, name: str) -> Path:
        """Create and return a visible, empty ``<name>-<timestamp>`` folder (a sweep's or a
        campaign's: its runs inside are atomic, the folder itself is filled as they finish)."""
        self.root.mkdir(parents=True, exist_ok=True)
        while True:
            folder = self._final_path(name, dt.datetime.now())
            try:
                folder.mkdir()
            except FileExistsError:  # taken between the check and the mkdir
                continue
            return folder
