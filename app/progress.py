"""Progress line for long runs: simulated time, steps per second, estimated wall time left."""
import sys
import time


class Progress:
    def __init__(self, end_time: float, interval: float = 2.0, quiet: bool = False, stream=None,
                 start_time: float = 0.0):
        self.end_time = end_time
        self.start_time = start_time   # of this session (a resumed run's checkpoint): the time left is from its pace
        self.interval = interval
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self._last = self.start

    def update(self, t: float, steps: int, force: bool = False, extra="") -> None:
        """`extra`: text for the end of the line, or a function giving it (called only when a line is printed:
        it may ask services for their status)."""
        now = time.perf_counter()
        if self.quiet or (not force and now - self._last < self.interval):
            return
        if callable(extra):
            extra = extra()
        self._last = now
        wall = now - self.start
        frac = min(t / self.end_time, 1.0) if self.end_time > 0 else 1.0
        span = self.end_time - self.start_time
        done = (t - self.start_time) / span if span > 0 else 1.0
        left = wall * (1.0 - done) / done if done > 0 else float("nan")
        rate = steps / wall if wall > 0 else 0.0
        print(f"  t = {t:.5g} / {self.end_time:.5g} s ({100 * frac:5.1f} %)  {rate:8.0f} steps/s  "
              f"wall {wall:7.1f} s  left ~{left:6.0f} s{'  ' + extra if extra else ''}", file=self.stream, flush=True)

    @property
    def wall_time(self) -> float:
        return time.perf_counter() - self.start
