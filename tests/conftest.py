"""Helpers shared by the tests."""

import sys
import threading
from collections.abc import Callable

import pytest


def _race(work: Callable[[int], None], threads: int = 4, switch_s: float = 1e-6) -> None:
    """``work(k)`` on ``threads`` threads at once, switching every ``switch_s`` seconds
    (often enough to land inside each other's steps); the interval is put back after."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(switch_s)
    try:
        running = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
        for th in running:
            th.start()
        for th in running:
            th.join()
    finally:
        sys.setswitchinterval(old)


@pytest.fixture
def race() -> Callable[..., None]:
    """``_race``: run a test's work on several threads at once."""
    return _race
