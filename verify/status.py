"""The verdict of a check or a claim."""

from __future__ import annotations

import enum


class Status(enum.StrEnum):
    """PASS: established; FAIL: refuted (or required and not established); WARN: not established either way."""

    PASS = "pass"
    FAIL = "fail"
    WARN = "warn"
