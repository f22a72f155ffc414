"""A tiny progress reporter on stderr (no dependencies).

On a terminal it redraws one line with ``\\r`` at most :data:`MAX_RATE_HZ` times a
second and ends it with a newline. Elsewhere (logs, CI) it prints one line when the
step ends, ``label: count/total in 1.23 s``, and nothing for steps that take less than
:data:`QUIET_BELOW_S` seconds.

Example
-------
>>> with Progress(len(passes), "passes") as bar:   # doctest: +SKIP
...     for p in passes:
...         work(p)
...         bar.update()
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress", "MAX_RATE_HZ", "QUIET_BELOW_S"]

#: Most redraws per second on a terminal.
MAX_RATE_HZ = 10.0
#: Non-terminal output: steps shorter than this (seconds) print nothing.
QUIET_BELOW_S = 1.0


class Progress:
    """Progress of one long step.

    Parameters
    ----------
    total : int or None
        Number of units of work (None if unknown).
    label : str
        What is counted, e.g. ``"pass 1/3: CC points"``.
    enabled : bool, optional
        False makes every method a no-op.
    stream : file-like, optional
        Default: ``sys.stderr`` at the time of the call.
    clock : callable, optional
        Monotonic time source in seconds (for tests).
    """

    def __init__(self, total, label: str, enabled: bool = True, stream=None,
                 clock=time.monotonic):
        self.total = None if total is None else int(total)
        self.label = label
        self.enabled = enabled
        self.count = 0
        self._stream = stream
        self._clock = clock
        self._start = clock()
        self._last_draw = None
        self._closed = False
        self._drawn = False

    # ------------------------------------------------------------------ helpers
    @property
    def stream(self):
        return self._stream if self._stream is not None else sys.stderr

    def _is_tty(self) -> bool:
        try:
            return bool(self.stream.isatty())
        except (AttributeError, ValueError):
            return False

    @property
    def elapsed(self) -> float:
        return self._clock() - self._start

    def _text(self) -> str:
        count = f"{self.count}/{self.total}" if self.total is not None else f"{self.count}"
        if self.total:
            count += f" ({100.0 * self.count / self.total:.0f}%)"
        return f"{self.label}: {count} in {self.elapsed:.2f} s"

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # closed or broken stderr: progress is optional
            self.enabled = False

    # ------------------------------------------------------------------ API
    def update(self, n: int = 1) -> None:
        """Count ``n`` more units done; redraw on a terminal if due."""
        self.count += n
        if not self.enabled or self._closed or not self._is_tty():
            return
        now = self._clock()
        if self._last_draw is None or now - self._last_draw >= 1.0 / MAX_RATE_HZ:
            self._last_draw = now
            self._drawn = True
            self._write("\r" + self._text() + "\x1b[K")

    def close(self) -> None:
        """Finish the line (terminal) or print the one summary line (long steps)."""
        if self._closed:
            return
        self._closed = True
        if not self.enabled:
            return
        if self._is_tty():
            self._write("\r" + self._text() + "\x1b[K\n")
        elif self.elapsed >= QUIET_BELOW_S:
            self._write(self._text() + "\n")

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self.enabled and not self._closed:
            # end a half-drawn terminal line so the error message starts on its own
            self._closed = True
            if self._is_tty() and self._drawn:
                self._write("\n")
            return
        self.close()
