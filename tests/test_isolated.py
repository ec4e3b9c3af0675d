"""isolated_map: one forked process per item; crashes and hangs become on_failure values."""

from __future__ import annotations

import multiprocessing as mp
import os
import time

import pytest

from lato2.utils.isolated import exit_reason, isolated_map
from lato2.utils.parallel import pmap

pytestmark = pytest.mark.skipif(
    "fork" not in mp.get_all_start_methods(), reason="local functions in children need fork"
)


def _work(x: int) -> int | None:
    if x == 3:
        os._exit(7)  # dies without answering
    if x == 5:
        time.sleep(60)  # hangs past the timeout
    return None if x == 0 else x * x  # None is a real result, not a missing one


def test_results_in_order_with_crash_and_timeout() -> None:
    items = list(range(7))
    got = isolated_map(_work, items, 3, 2.0, lambda x, why: f"{x}: {why}", desc="test")
    assert got == [None, 1, 4, "3: worker_crash: exit code 7", 16, "5: timeout: over 2 s", 36]


def test_worker_count_does_not_change_the_output() -> None:
    items = [1, 2, 4, 6]
    one = isolated_map(_work, items, 1, 30.0, lambda x, why: why, desc="test")
    assert one == isolated_map(_work, items, 4, 30.0, lambda x, why: why, desc="test")
    assert one == pmap(_work, items, 1, desc="test") == [1, 4, 16, 36]


def test_exit_reason_names_the_signal() -> None:
    assert exit_reason(-11) == "worker_crash: SIGSEGV"
    assert exit_reason(-999) == "worker_crash: signal 999"
    assert exit_reason(2) == "worker_crash: exit code 2"
