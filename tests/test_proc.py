"""Process helpers: long work in a background session of its own, at a low CPU weight."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from ers.errors import ErsError
from ers.proc import ChildDied, call_in_background_session

AUTOGROUP = Path("/proc/self/autogroup")


def _where() -> dict[str, object]:
    return {
        "pid": os.getpid(),
        "session_leader": os.getsid(0) == os.getpid(),
        "nice": os.getpriority(os.PRIO_PROCESS, 0),
        "autogroup": AUTOGROUP.read_text().strip() if AUTOGROUP.exists() else None,
    }


def test_the_answer_comes_from_a_child_leading_its_own_low_weight_session() -> None:
    before = AUTOGROUP.read_text().strip() if AUTOGROUP.exists() else None
    where = call_in_background_session(_where, nice=7)
    assert where["pid"] != os.getpid()
    assert where["session_leader"] is True
    assert where["nice"] == max(7, os.getpriority(os.PRIO_PROCESS, 0))
    if before is not None:
        assert str(where["autogroup"]).endswith("nice 7"), where
        # the caller's own session keeps its weight
        assert AUTOGROUP.read_text().strip() == before


def test_an_exception_in_the_child_is_raised_in_the_caller() -> None:
    def fail() -> None:
        raise ErsError("no training data: the message survives the trip")

    with pytest.raises(ErsError, match="survives the trip"):
        call_in_background_session(fail)


def test_a_child_killed_outright_is_reported_not_waited_for() -> None:
    def die() -> None:
        os.kill(os.getpid(), signal.SIGKILL)

    with pytest.raises(ChildDied, match="exit code -9"):
        call_in_background_session(die)
