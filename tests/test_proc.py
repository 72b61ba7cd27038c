"""Process helpers: a worker's own session gets the CPU weight of its nice value."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

AUTOGROUP = Path("/proc/self/autogroup")
PROBE = (
    "import sys; from ers.proc import lower_session_priority; "
    "ok = lower_session_priority(int(sys.argv[1])); "
    "print(ok, open('/proc/self/autogroup').read().strip())"
)


@pytest.mark.skipif(not AUTOGROUP.exists(), reason="no autogroup scheduling on this kernel")
def test_a_session_leader_weights_its_session_and_others_are_left_alone() -> None:
    # as ers serve starts its workers: a session of their own
    leader = subprocess.run(
        [sys.executable, "-c", PROBE, "7"],
        capture_output=True,
        text=True,
        timeout=60,
        start_new_session=True,
        check=True,
    ).stdout
    assert leader.startswith("True ") and leader.rstrip().endswith("nice 7"), leader
    # run from a terminal (here: pytest's session): the terminal's weight is not touched
    before = AUTOGROUP.read_text().strip()
    member = subprocess.run(
        [sys.executable, "-c", PROBE, "9"], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    assert member.startswith("False "), member
    assert AUTOGROUP.read_text().strip() == before
