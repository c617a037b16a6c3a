"""One progress reporter for every long command: a bar with rate and time left on stderr.

It is tqdm's bar, shown only when stderr is a terminal (logs and pipes stay clean) and when
the caller enables it; notes (one line each: resuming, waiting, a summary) are printed on
stderr whenever it is enabled, terminal or not.
"""

from __future__ import annotations

import sys

from tqdm import tqdm

__all__ = ["Progress"]


class Progress:
    """Counts work done (flights, points, steps) towards ``total``.

    Args:
      total: the amount of work, or None if unknown.
      desc: a short label in front of the bar.
      unit: what is counted (``'flight'``: the bar shows flights/s).
      enabled: False silences the bar and the notes.
      initial: work already done before this process started (a resumed sweep).
    """

    def __init__(
        self,
        total: int | None,
        desc: str,
        unit: str = "flight",
        enabled: bool = True,
        initial: int = 0,
    ):
        self.enabled = bool(enabled)
        self.done = int(initial)
        self._bar = tqdm(
            total=total,
            desc=desc,
            unit=unit,
            initial=initial,
            disable=not (self.enabled and sys.stderr.isatty()),
            file=sys.stderr,
            dynamic_ncols=True,
            smoothing=0.1,
            leave=True,
        )

    def update(self, n: int, **postfix) -> None:
        """``n`` more units done; ``postfix`` (e.g. the current objective) shown after the
        bar."""
        self.done += int(n)
        if postfix:
            self._bar.set_postfix(postfix, refresh=False)
        self._bar.update(int(n))

    def note(self, text: str) -> None:
        """A line on stderr (above the bar on a terminal)."""
        if self.enabled:
            self._bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
