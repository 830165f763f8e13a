"""A sweep's progress (app.runs.sweep): one bar on the terminal (done / total, failed, elapsed,
time left, runs a minute), redrawn in place, or a line every PLAIN_PERIOD_S when the output is
not a terminal (a log file, CI); a line a run only with --verbose; and DIR/progress.json,
rewritten as each run ends, for watching a long sweep from another shell."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

BAR_WIDTH = 24
PLAIN_PERIOD_S = 30.0


def _clock(seconds: float | None) -> str:
    if seconds is None or seconds != seconds:
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


class SweepProgress:
    def __init__(self, title: str, total: int, resumed: int, out_dir: Path, options,
                 stream=None):
        self.title, self.total, self.resumed = title, total, resumed
        self.done = resumed            # resumed runs count as done
        self.failed = 0
        self.path = Path(out_dir) / "progress.json"
        self.verbose = options.verbose
        self.backend, self.jobs = options.backend, options.workers
        self._stream = sys.stderr if stream is None else stream
        self._tty = bool(getattr(self._stream, "isatty", lambda: False)())
        self._t0 = time.monotonic()
        self._last_plain = -float("inf")
        extra = f", {resumed} already done (--resume)" if resumed else ""
        self._line(f"{title}: {total} runs on {self.backend} ({self.jobs} at once){extra}")
        self._write(False)
        self._draw(force=True)

    @property
    def figures(self) -> dict:
        elapsed = time.monotonic() - self._t0
        ran = self.done - self.resumed
        rate = ran / elapsed * 60.0 if elapsed > 0 and ran else None
        left = self.total - self.done
        eta = None if rate is None else left / rate * 60.0
        return {"title": self.title, "total": self.total, "done": self.done,
                "failed": self.failed, "resumed": self.resumed, "elapsed_s": round(elapsed, 1),
                "eta_s": None if eta is None else round(eta, 1),
                "runs_per_minute": None if rate is None else round(rate, 2),
                "backend": self.backend, "jobs": self.jobs}

    def update(self, outcome) -> None:
        self.done += 1
        self.failed += not outcome.ok
        if self.verbose or not outcome.ok:
            what = "ok" if outcome.ok else f"FAILED: {outcome.error}"
            self._line(f"  {outcome.spec.label}: {what} ({outcome.wall_s:.1f} s)")
        self._write(False)
        self._draw(force=self.done == self.total)

    def close(self, interrupted: bool) -> None:
        self._write(True, interrupted)
        if self._tty or self.done != self.total:    # (else the last update drew it)
            self._draw(force=True)
        if self._tty:
            self._stream.write("\n")
        f = self.figures
        end = "interrupted (Ctrl-C): the finished runs are kept" if interrupted else "done"
        self._line(f"{self.title}: {end}; {f['done']}/{f['total']} runs, {f['failed']} failed, "
                   f"in {_clock(f['elapsed_s'])}")

    def _draw(self, force: bool = False) -> None:
        f = self.figures
        filled = int(BAR_WIDTH * f["done"] / max(f["total"], 1))
        rate = "-" if f["runs_per_minute"] is None else f"{f['runs_per_minute']:.1f}"
        text = (f"[{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {f['done']}/{f['total']} done, "
                f"{f['failed']} failed, {_clock(f['elapsed_s'])} elapsed, "
                f"~{_clock(f['eta_s'])} left, {rate} runs/min")
        if self._tty:
            self._stream.write("\r" + text + "\033[K")
            self._stream.flush()
        elif force or time.monotonic() - self._last_plain >= PLAIN_PERIOD_S:
            self._last_plain = time.monotonic()
            self._line(text)

    def _line(self, text: str) -> None:
        if self._tty:
            text = "\r\033[K" + text
        self._stream.write(text + "\n")
        self._stream.flush()

    def _write(self, finished: bool, interrupted: bool = False) -> None:
        figures = {**self.figures, "finished": finished, "interrupted": interrupted}
        part = self.path.with_suffix(".part")
        part.write_text(json.dumps(figures, indent=1) + "\n")
        part.replace(self.path)
