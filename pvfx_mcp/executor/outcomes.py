"""Outcome vocabulary (the corpus's) and the two errors the executor raises."""

from __future__ import annotations

from enum import Enum

from pvfx_mcp.errors import PvfxError


class Outcome(str, Enum):
    OK = "OK"
    REFUSE = "REFUSE"  # rejected before any user code ran
    ERROR = "ERROR"  # user code raised at run time
    MEMORY = "MEMORY"  # MemoryError / size check / RLIMIT_AS
    TIMEOUT = "TIMEOUT"  # killed at the wall-clock deadline
    REJECT = "REJECT"  # returned, but the result failed the checks


class FieldRefused(PvfxError):
    """The source was refused by the text checks, the parser or the validator."""

    outcome = Outcome.REFUSE

    def __init__(self, message: str, line: int | None = None, col: int | None = None, rule: str = ""):
        self.message = message
        self.line = line
        self.col = col
        self.rule = rule
        where = f"line {line}, column {col}: " if line is not None and col is not None else (
            f"line {line}: " if line is not None else "")
        super().__init__(f"field refused ({rule}): {where}{message}" if rule else f"field refused: {where}{message}")

    def to_dict(self) -> dict:
        return {"outcome": self.outcome.value, "message": self.message, "line": self.line,
                "col": self.col, "rule": self.rule}


class FieldFailure(PvfxError):
    """The field ran (or was started) and failed: ERROR, MEMORY, TIMEOUT or REJECT."""

    def __init__(self, outcome: Outcome, message: str, line: int | None = None,
                 function: str | None = None, t: float | None = None):
        self.outcome = Outcome(outcome)
        self.message = message
        self.line = line
        self.function = function
        self.t = t
        where = []
        if function:
            where.append(f"in {function}()")
        if line is not None:
            where.append(f"line {line}")
        if t is not None:
            where.append(f"t={t:g}")
        prefix = f"field {self.outcome.value}" + (f" ({', '.join(where)})" if where else "")
        super().__init__(f"{prefix}: {message}")

    def to_dict(self) -> dict:
        return {"outcome": self.outcome.value, "message": self.message, "line": self.line,
                "function": self.function, "t": self.t}
