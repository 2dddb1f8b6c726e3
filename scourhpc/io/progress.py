"""Progress reporting for the time loop: a redrawn bar on a terminal, plain log lines otherwise."""

from __future__ import annotations

import sys
import time as _time
from typing import TextIO

_REDRAW_S = 0.2  # at most ~5 redraws per second: more is flicker and wasted syscalls
_BAR_WIDTH = 24


def _fmt_duration(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "--:--"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h:d}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """Report simulated time, dt, step rate and ETA towards ``end_time``.

    ``update`` is cheap enough to call every step: the wall clock is only read every ``_check_every`` calls,
    a stride adapted so that it is read roughly ten times per redraw interval.
    """

    def __init__(
        self,
        end_time: float,
        *,
        enabled: bool = True,
        stream: TextIO | None = None,
        log_interval_s: float = 5.0,
    ) -> None:
        self.end_time = float(end_time)
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.interval = _REDRAW_S if self.tty else float(log_interval_s)
        self._t0 = _time.perf_counter()
        self._last_emit = self._t0
        self._last_check = self._t0
        self._first_step: int | None = None
        self._calls = 0
        self._check_every = 1
        self._t = 0.0
        self._dt = 0.0
        self._step = 0

    def update(self, t: float, dt: float, step: int) -> None:
        if not self.enabled:
            return
        self._t, self._dt, self._step = t, dt, step
        if self._first_step is None:
            self._first_step = step
        self._calls += 1
        if self._calls < self._check_every:
            return
        self._calls = 0
        now = _time.perf_counter()
        # Adapt the stride so the clock is read ~10 times per interval whatever the step cost.
        since = now - self._last_check
        self._last_check = now
        if since < self.interval / 20:
            self._check_every = min(self._check_every * 2, 256)
        elif since > self.interval / 5 and self._check_every > 1:
            self._check_every //= 2
        if now - self._last_emit >= self.interval:
            self._last_emit = now
            self._emit(now)

    def _rates(self, now: float) -> tuple[float, float, float]:
        elapsed = max(now - self._t0, 1e-12)
        steps = self._step - (self._first_step or 0)
        rate = steps / elapsed
        frac = min(max(self._t / self.end_time, 0.0), 1.0) if self.end_time > 0 else 1.0
        sim_rate = self._t / elapsed
        eta = (self.end_time - self._t) / sim_rate if sim_rate > 0 else float("inf")
        return frac, rate, max(eta, 0.0)

    def _emit(self, now: float) -> None:
        frac, rate, eta = self._rates(now)
        if self.tty:
            filled = int(frac * _BAR_WIDTH)
            bar = "#" * filled + "-" * (_BAR_WIDTH - filled)
            line = (
                f"\r[{bar}] {100 * frac:5.1f}%  t={self._t:.4g}/{self.end_time:.4g} s  dt={self._dt:.3g} s  "
                f"{rate:.1f} steps/s  eta {_fmt_duration(eta)} "
            )
            self.stream.write(line)
        else:
            self.stream.write(
                f"t={self._t:.6g} s  dt={self._dt:.3g} s  step={self._step}  steps/s={rate:.1f}  "
                f"eta={_fmt_duration(eta)}\n"
            )
        self.stream.flush()

    def close(self, status: str) -> None:
        """Print a final line with the outcome (and end the redrawn bar's line on a terminal)."""
        if not self.enabled:
            return
        now = _time.perf_counter()
        self._emit(now)
        if self.tty:
            self.stream.write("\n")
        elapsed = now - self._t0
        self.stream.write(f"{status}: t={self._t:.6g} s  steps={self._step}  wall={_fmt_duration(elapsed)}\n")
        self.stream.flush()
