"""What the machine is doing: the cores other processes keep busy, and the torch threads a
worker takes beside them."""

from __future__ import annotations

import subprocess
import sys
import time

from backend.machine import AUTO_MAX_THREADS, OtherLoad, choose_threads


def test_threads_follow_the_load_with_a_dead_band() -> None:
    assert choose_threads(0.05, current=1, cores=2) == AUTO_MAX_THREADS == 2  # idle: two
    assert choose_threads(1.6, current=2, cores=2) == 1  # beside two busy processes: one
    assert choose_threads(0.5, current=2, cores=2) == 2 and choose_threads(0.5, current=1, cores=2) == 1
    assert choose_threads(None, current=2, cores=2) == 2  # no reading: keep what it has
    assert choose_threads(0.0, current=1, cores=1) == 1  # never more threads than cores
    assert choose_threads(0.0, current=1, cores=16) == AUTO_MAX_THREADS


def test_other_processes_count_and_this_one_does_not() -> None:
    def spin(seconds: float) -> None:
        t_end = time.perf_counter() + seconds
        while time.perf_counter() < t_end:
            pass

    load = OtherLoad()
    spin(1.0)  # this process, busy: not "others"
    ours = load.cores_busy()
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        load.cores_busy()
        time.sleep(1.5)
        theirs = load.cores_busy()
    finally:
        burner.kill()
        burner.wait()
    assert ours is not None and theirs is not None
    assert theirs - ours > 0.6, (ours, theirs)  # one busy process is about one core more
