"""The thread governor (core/threads.py): fewer threads while other processes use the cores, all of them again
when they stop, nothing changed when the user fixed the count; and the watch it decides by (core/cpu_share.py)
sees a competing process."""
import os
import subprocess
import sys
import time

import numba
import pytest

from sphfsi.core import cpu_share, threads
from sphfsi.core.threads import ThreadGovernor, kernel_threads


class FakeWatch:
    """Other processes' CPU as the test says."""

    available = True

    def __init__(self, others):
        self.value = others
        self.samples = 0

    def sample(self):
        self.samples += 1

    def others(self):
        return self.value if self.samples > 1 else None


@pytest.fixture
def restore_numba_threads():
    before = numba.get_num_threads()
    yield
    numba.set_num_threads(before)


def _compute(governor, times=1, seconds=0.0):
    """`times` computations of `seconds` each (the governor's clock: monotonic time, moved on by the test)."""
    seen = []
    for _ in range(times):
        with governor.computing():
            seen.append(numba.get_num_threads())
            CLOCK[0] += seconds
    return seen


CLOCK = [1000.0]


@pytest.fixture(autouse=True)
def test_clock(monkeypatch):
    monkeypatch.setattr(threads, "_now", lambda: CLOCK[0])


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs a pool of two threads")
def test_a_competitor_takes_one_thread_away_and_leaving_gives_it_back(restore_numba_threads):
    watch = FakeWatch(others=1.0)
    governor = ThreadGovernor(ceiling=2, adaptive=True, watch=watch, cores=2)
    half = threads.DECIDE_AFTER / 2
    assert _compute(governor, 2, half) == [2, 2]      # a verdict DECIDE_AFTER seconds after the first look
    assert _compute(governor, 2, half) == [1, 1]
    watch.value = 0.1
    assert _compute(governor, 2, half) == [1, 1]
    assert _compute(governor, 1, half) == [2]
    assert governor.changes == 2
    assert governor.summary()["policy"] == "adaptive" and set(governor.summary()["seconds"]) == {"1", "2"}


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs a pool of two threads")
def test_half_a_core_taken_keeps_both_threads_and_one_and_a_half_leaves_one(restore_numba_threads):
    for others, expected in ((0.4, 2), (0.6, 1), (1.6, 1)):
        governor = ThreadGovernor(ceiling=2, adaptive=True, watch=FakeWatch(others), cores=2)
        _compute(governor, 1, threads.DECIDE_AFTER)
        assert governor.current == expected, others


def test_a_count_the_user_fixed_is_left_alone(restore_numba_threads):
    numba.set_num_threads(1)
    governor = ThreadGovernor(ceiling=numba.config.NUMBA_NUM_THREADS, adaptive=False,
                              watch=FakeWatch(0.0), cores=2)
    assert _compute(governor, 3, threads.DECIDE_AFTER) == [1, 1, 1]
    assert governor.summary()["policy"] == "fixed" and governor.changes == 0


def test_the_users_settings_make_the_count_fixed(monkeypatch):
    monkeypatch.delenv("SPHFSI_THREADS", raising=False)
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    assert not threads.user_fixed_count()
    monkeypatch.setenv("SPHFSI_THREADS", "1")
    assert threads.user_fixed_count()


def test_a_computation_inside_another_is_counted_once(restore_numba_threads):
    governor = ThreadGovernor(ceiling=2, adaptive=True, watch=FakeWatch(0.0), cores=2)
    with governor.computing():
        with governor.computing():
            CLOCK[0] += 0.25
    assert governor.seconds == {2: pytest.approx(0.25)}


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs a pool of two threads")
def test_a_kernel_family_never_runs_on_more_threads_than_the_governor_left(restore_numba_threads):
    numba.set_num_threads(1)
    with kernel_threads(2):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == 1


def test_the_stat_file_is_read_for_the_cores_asked_for(tmp_path):
    stat = tmp_path / "stat"
    # user nice system idle iowait irq softirq steal: busy = user + nice + system + irq + softirq
    stat.write_text("cpu  30 0 0 100 0 0 0 0\ncpu0 10 1 2 50 7 3 4 99\ncpu1 20 0 0 50 0 0 0 0\nintr 5\n")
    tick = cpu_share._tick()
    assert cpu_share.cores_busy_seconds({0}, str(stat)) == pytest.approx(20 / tick)
    assert cpu_share.cores_busy_seconds(None, str(stat)) == pytest.approx(40 / tick)
    assert cpu_share.cores_busy_seconds(None, str(tmp_path / "absent")) is None


def _others_while_waiting(seconds=1.0, run_root=None):
    watch = cpu_share.CpuShareWatch(run_root=run_root)
    watch.sample()
    time.sleep(seconds)
    watch.sample()
    return watch.others()


@pytest.mark.skipif(not cpu_share.CpuShareWatch().available, reason="needs /proc/stat")
def test_the_watch_sees_a_competing_process():
    # judged against what the competitor itself used, not against an idle baseline: with the cores already busy
    # (another run beside the suite) a spinning process adds little to the machine's total
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        before = cpu_share.process_cpu_seconds(busy.pid)
        loaded = _others_while_waiting()
        used = cpu_share.process_cpu_seconds(busy.pid) - before
    finally:
        busy.kill()
        busy.wait()
    assert used > 0.2                                   # it did compete for the second
    assert loaded >= 0.8 * used, (loaded, used)         # and the watch counts it among the others


@pytest.mark.skipif(not cpu_share.CpuShareWatch().available, reason="needs /proc/stat")
def test_a_process_of_the_run_is_no_competitor():
    """A service's coupler and the coupler's children take turns with it: their CPU is the run's."""
    import os
    baseline = _others_while_waiting()
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])   # a child of this process
    try:
        time.sleep(0.3)
        as_root = _others_while_waiting(run_root=os.getpid())
    finally:
        busy.kill()
        busy.wait()
    assert as_root - baseline < 0.3, (baseline, as_root)


def test_a_process_cpu_time_is_read_and_a_gone_one_is_none():
    import os
    assert cpu_share.process_cpu_seconds(os.getpid()) > 0.0
    assert cpu_share.process_cpu_seconds(2 ** 22 + 12345) is None
