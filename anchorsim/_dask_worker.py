"""Set up in each worker process of a local Dask cluster (``LocalCluster(preload=...)``).

The terminal's Ctrl-C reaches the whole foreground process group: the sweep's own process
stops its workers, so a worker ignores SIGINT instead of printing its traceback.
"""

from __future__ import annotations

import contextlib
import signal
from typing import Any


def dask_setup(worker: Any) -> None:
    with contextlib.suppress(ValueError):  # not the main thread: nothing to set
        signal.signal(signal.SIGINT, signal.SIG_IGN)
