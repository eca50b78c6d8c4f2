"""Progress display for long work (tqdm), shown only when stderr is a terminal."""

from __future__ import annotations

import sys
from typing import TextIO

from tqdm import tqdm


class TerminalProgress:
    """Callable ``(stage, k, total)``: one tqdm bar per stage on a TTY, silent otherwise."""

    def __init__(self, label: str, stream: TextIO | None = None, min_interval: float = 0.1) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.min_interval = min_interval
        self._bar: tqdm | None = None  # type: ignore[type-arg]
        self._stage = ""

    def __call__(self, stage: str, k: int, total: int) -> None:
        if not self.enabled:
            return
        if self._bar is None or stage != self._stage:
            self.done()
            self._stage = stage
            self._bar = tqdm(
                total=total, desc=f"{self.label}: {stage}", file=self.stream, leave=False, mininterval=self.min_interval
            )
        self._bar.update(k - self._bar.n)

    def done(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
