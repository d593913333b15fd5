"""Where the kernels' thread count comes from: --threads, else SPHFSI_THREADS, else numba's default; values
outside 1 to the cores are refused naming their source and the range."""
import os

import pytest

from sphfsi.core import thread_count


def test_the_option_wins_over_the_environment(monkeypatch):
    monkeypatch.setenv(thread_count.ENV, "1")
    assert thread_count.requested(thread_count.cores()) == (thread_count.cores(), "--threads")


def test_the_environment_is_taken_without_the_option(monkeypatch):
    monkeypatch.setenv(thread_count.ENV, "1")
    assert thread_count.requested(None) == (1, thread_count.ENV)


def test_neither_leaves_numbas_default(monkeypatch):
    monkeypatch.delenv(thread_count.ENV, raising=False)
    assert thread_count.requested(None) == (None, "numba's default")


@pytest.mark.parametrize("value", [0, -1, 10 ** 6])
def test_a_count_outside_the_cores_is_refused_naming_the_range(value):
    with pytest.raises(ValueError, match=rf"--threads {value}: threads must be 1 to {thread_count.cores()}"):
        thread_count.requested(value)


@pytest.mark.parametrize("text", ["abc", "1.5", "0"])
def test_a_bad_environment_value_is_refused_naming_the_variable(monkeypatch, text):
    monkeypatch.setenv(thread_count.ENV, text)
    with pytest.raises(ValueError, match=thread_count.ENV):
        thread_count.requested(None)


def test_applying_a_count_sets_numbas_and_the_childrens(monkeypatch):
    import numba
    from sphfsi.core.threads import threads_for
    # recorded, so that the values apply() sets are undone after the test
    monkeypatch.setenv(thread_count.ENV, "")
    monkeypatch.setenv("NUMBA_NUM_THREADS", "")
    before = numba.get_num_threads()
    try:
        thread_count.apply(1)
        assert numba.get_num_threads() == 1
        assert threads_for(10 ** 6, 300) == 1      # the solid's kernels follow it
        import os
        assert os.environ[thread_count.ENV] == "1"
    finally:
        numba.set_num_threads(before)


def test_a_count_applied_after_numbas_pool_started_leaves_later_compilations_working(tmp_path):
    # numba imported and its pool started (by a cached kernel) before the count is applied, then a kernel compiled:
    # numba refuses a NUMBA_NUM_THREADS changed under a running pool, so apply() must not change it then
    import subprocess
    import sys
    script = (
        "import os\n"
        "os.environ.pop('NUMBA_NUM_THREADS', None); os.environ.pop('SPHFSI_THREADS', None)\n"
        "import numba, numpy as np\n"
        "@numba.njit(parallel=True)\n"
        "def total(a):\n"
        "    s = 0.0\n"
        "    for i in numba.prange(a.shape[0]):\n"
        "        s += a[i]\n"
        "    return s\n"
        "total(np.ones(8))\n"
        "from sphfsi.core import thread_count\n"
        "thread_count.apply(1)\n"
        "@numba.njit\n"
        "def later(x):\n"
        "    return x + 1\n"
        "print(later(1), numba.get_num_threads(), os.environ['SPHFSI_THREADS'])\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, env={k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"})
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["2", "1", "1"]


def test_a_count_applied_before_numbas_pool_started_sizes_the_pool(tmp_path):
    import subprocess
    import sys
    script = ("import os\nos.environ.pop('NUMBA_NUM_THREADS', None)\nimport numba\n"
              "from sphfsi.core import thread_count\nthread_count.apply(1)\n"
              "print(numba.config.NUMBA_NUM_THREADS, os.environ['NUMBA_NUM_THREADS'])\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["1", "1"]
