"""The spare-core helper is offered only while the machine has an idle core."""

from __future__ import annotations

import os

import pytest

from service.spare_core import LOADAVG, SpareCore

pytestmark = pytest.mark.skipif(
    not os.path.exists(LOADAVG) or len(os.sched_getaffinity(0)) < 2,
    reason="needs Linux's /proc/loadavg and two cores",
)


def test_the_helper_is_offered_below_the_core_count_and_withheld_at_it() -> None:
    spare = SpareCore()
    try:
        running = spare.running()
        assert running is not None and running >= 1  # this test's own thread runs
        spare.cores = 10**6  # every core idle but ours: offered
        helper = spare.spare()
        assert helper is not None and helper.submit(lambda: 42).result(timeout=10) == 42
        spare.cores = 1  # as busy as it gets: withheld
        assert spare.spare() is None
    finally:
        spare.close()
    assert spare.spare() is None  # closed: never offered again


def test_turned_off_it_is_never_offered() -> None:
    spare = SpareCore(enabled=False)
    spare.cores = 10**6
    assert spare.spare() is None
    spare.close()
