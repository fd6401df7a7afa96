"""A `ProgressSink` for the terminal: one tqdm bar per stage on a terminal; otherwise (logs,
CI) a line at every tenth of a stage that takes a while, and one when it ends. On stderr."""

from __future__ import annotations

import sys
import time
from typing import IO

from tqdm import tqdm

_STEPS = 1000
# Without a terminal, stages shorter than this print only their final line.
_QUIET_SECONDS = 5.0


class TqdmProgress:
    """`[i/n] stage |bar| message` per stage; finished and skipped stages leave one line."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        self._stream = stream or sys.stderr
        self._bars = bool(getattr(self._stream, "isatty", lambda: False)())
        self._bar: tqdm | None = None
        self._label = ""
        self._logged_tenths = 0
        self._started = time.monotonic()

    def stage_started(self, name: str, index: int, total: int) -> None:
        self._close()
        self._label = f"[{index + 1}/{total}] {name}"
        self._logged_tenths = 0
        self._started = time.monotonic()
        if self._bars:
            self._bar = tqdm(
                total=_STEPS,
                desc=self._label,
                file=self._stream,
                leave=True,
                dynamic_ncols=True,
                mininterval=0.5,
                bar_format="{desc:<22} {percentage:3.0f}%|{bar:24}| {elapsed} {postfix}",
            )

    def stage_progress(self, name: str, fraction: float, message: str = "") -> None:
        if self._bar is None:
            tenths = int(fraction * 10)
            slow = time.monotonic() - self._started >= _QUIET_SECONDS
            if slow and 0 < tenths < 10 and tenths > self._logged_tenths:
                self._logged_tenths = tenths
                print(f"{self._label:<22} {100 * fraction:3.0f}% {message}", file=self._stream, flush=True)
            return
        self._bar.n = int(round(fraction * _STEPS))
        self._bar.set_postfix_str(message, refresh=False)
        self._bar.refresh()

    def stage_finished(self, name: str, seconds: float, skipped: bool) -> None:
        if self._bar is not None and not skipped:
            self._bar.n = _STEPS
            self._bar.set_postfix_str(f"{seconds:.1f} s", refresh=False)
            self._close()
            return
        if self._bar is not None:
            self._bar.leave = False
            self._close()
        status = "done earlier, skipped" if skipped else f"done in {seconds:.1f} s"
        print(f"{self._label:<22} {status}", file=self._stream, flush=True)

    def _close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
