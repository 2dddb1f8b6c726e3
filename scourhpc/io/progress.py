"""Progress reporting for the time loop: a tqdm bar on a terminal, plain greppable log lines otherwise."""

from __future__ import annotations

import math
import shutil
import sys
import time as _time
from typing import TextIO

from tqdm import tqdm

_REDRAW_S = 0.2  # at most ~5 redraws per second: more is flicker and wasted syscalls
_BAR_WIDTH = 24
# simulated time is the bar's unit; tqdm's rate and ETA are then sim seconds per wall second (average, smoothing 0)
_BAR_FORMAT = ("{percentage:5.1f}% |{bar:" + str(_BAR_WIDTH) + "}| t={n:.4g}/{total:.4g} s  dt={dt:.3g} s  "
               "{steps_s:.1f} steps/s  eta {remaining}")


def _fmt_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    return tqdm.format_interval(round(seconds))


class _Bar(tqdm):
    """tqdm with our own fields (dt, steps/s) in its format, and no monitor thread: a thread waking inside an
    MPI job or a signal handler's window is a risk for nothing, since `Progress` paces the redraws itself."""

    monitor_interval = 0

    def __init__(self, *args, **kwargs) -> None:
        self.extra = {"dt": 0.0, "steps_s": 0.0}
        super().__init__(*args, **kwargs)

    @property
    def format_dict(self) -> dict:
        return {**super().format_dict, **self.extra}


class Progress:
    """Report simulated time, dt, step rate and ETA towards ``end_time``; on MPI, enabled on rank 0 only.

    ``update`` is cheap enough to call every step: the wall clock is only read every ``_check_every`` calls,
    a stride adapted so that it is read roughly ten times per redraw interval. On a terminal the line is a tqdm
    bar redrawn in place (each redraw starts with '\\r', which lifecycle.Tee keeps out of run.log); elsewhere one
    plain ``t=... s  dt=... s  step=...`` line per ``log_interval_s``. ``close`` ends with one plain line,
    ``<status>: t=... s  steps=...  wall=...``, in both modes.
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
        self._bar: _Bar | None = None
        if enabled and self.tty:
            # the pacing is ours (mininterval 0: draw when told); total > 0 keeps the percentage defined; the size
            # given, since tqdm draws nothing on a terminal that reports 0 columns (a pty nobody sized)
            cols, rows = shutil.get_terminal_size((120, 24))
            self._bar = _Bar(total=self.end_time if self.end_time > 0 else 1.0, file=self.stream,
                             bar_format=_BAR_FORMAT, mininterval=0.0, miniters=1, smoothing=0.0, leave=True,
                             ascii="-#", ncols=cols, nrows=rows, dynamic_ncols=False)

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

    def _rate(self, now: float) -> float:
        return (self._step - (self._first_step or 0)) / max(now - self._t0, 1e-12)

    def _set_bar(self, now: float) -> None:
        b = self._bar
        b.n = min(max(self._t, 0.0), b.total)
        b.extra.update(dt=self._dt, steps_s=self._rate(now))

    def _emit(self, now: float) -> None:
        rate = self._rate(now)
        if self._bar is not None:
            self._set_bar(now)
            self._bar.refresh()
            return
        elapsed = max(now - self._t0, 1e-12)
        sim_rate = self._t / elapsed
        eta = max((self.end_time - self._t) / sim_rate, 0.0) if sim_rate > 0 else math.inf
        self.stream.write(f"t={self._t:.6g} s  dt={self._dt:.3g} s  step={self._step}  steps/s={rate:.1f}  "
                          f"eta={_fmt_duration(eta)}\n")
        self.stream.flush()

    def close(self, status: str) -> None:
        """Print a final line with the outcome (after the bar's last redraw, which tqdm ends with a newline)."""
        if not self.enabled:
            return
        now = _time.perf_counter()
        if self._bar is not None:
            self._set_bar(now)
            self._bar.close()  # its last redraw, then a newline
            self._bar = None
        else:
            self._emit(now)
        self.stream.write(f"{status}: t={self._t:.6g} s  steps={self._step}  wall={_fmt_duration(now - self._t0)}\n")
        self.stream.flush()
