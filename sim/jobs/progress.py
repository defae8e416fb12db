"""Progress display of the long commands (run, compare, sweep, screen, revisit): a ``tqdm`` bar with ETA.

Drawn on stderr only when stderr is a terminal (or when asked for); elsewhere (a log file, a pipe, CI)
nothing is written, not even a final newline. A message that must be printed while a bar is shown goes
through :meth:`Progress.write`, which clears the bar, prints the line and draws the bar again.

>>> with Progress(3, "runs", unit="run", enabled=False) as bar:
...     bar.update(1)
...     bar.set_postfix("ok")
"""

from __future__ import annotations

import sys

__all__ = ["Progress", "stderr_is_terminal"]

#: Seconds between two redraws of a bar (the engine calls the run's bar far more often).
REFRESH_S = 0.2


def stderr_is_terminal() -> bool:
    """Whether stderr is a terminal (where a progress bar belongs)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class Progress:
    """A progress bar: ``total`` steps of ``unit``, ``update``/``update_to``, ``set_postfix``, ``close``.

    Parameters
    ----------
    total : the number of steps (a float is fine: e.g. simulated days).
    desc : what is being done, shown before the bar.
    unit : the steps' unit, shown in the rate.
    enabled : draw it (None: when stderr is a terminal).
    fmt : tqdm's ``bar_format``; the default shows done/total, the elapsed time and the ETA.
    """

    def __init__(self, total: float, desc: str, *, unit: str = "it", enabled: bool | None = None,
                 fmt: str | None = None) -> None:
        self.enabled = stderr_is_terminal() if enabled is None else bool(enabled)
        self._bar = None
        if self.enabled:
            from tqdm import tqdm

            bar_format = fmt or ("{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} " + unit
                                 + " [{elapsed} elapsed, ETA {remaining}]{postfix}")
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                             mininterval=REFRESH_S, bar_format=bar_format, leave=True)

    def update(self, n: float = 1) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def update_to(self, done: float) -> None:
        """Set the steps done to ``done`` (no redraw sooner than ``REFRESH_S`` after the last one)."""
        if self._bar is not None:
            self._bar.update(done - self._bar.n)

    def set_postfix(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def write(self, line: str) -> None:
        """Print ``line`` on stderr above the bar (always, bar or not)."""
        if self._bar is not None:
            self._bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
