"""Decision sequence numbers: which ``decision_seq`` may still be answered (uint32 serial numbers)."""

from __future__ import annotations

_U32 = 1 << 32
_HALF = 1 << 31


def serial_newer(a: int, b: int) -> bool:
    """True when uint32 ``a`` comes after ``b`` (RFC 1982 serial-number arithmetic)."""
    d = (a - b) % _U32
    return 0 < d < _HALF


class SequenceGuard:
    """The floor of answered decisions: a request not newer than the last answered one is refused.

    Args:
        last: the last decision answered (None: none yet), e.g. from the state file.
    """

    def __init__(self, last: int | None = None) -> None:
        self.last: int | None = last

    def verdict(self, seq: int) -> str | None:
        """None when ``seq`` may be answered, else the refusal reason (``duplicate`` / ``out_of_order``)."""
        if self.last is None or serial_newer(seq, self.last):
            return None
        return "duplicate" if seq == self.last else "out_of_order"

    def advance(self, seq: int) -> int:
        """Record ``seq`` as answered; return how many sequence numbers were skipped since the last."""
        gap = 0 if self.last is None else max(0, (seq - self.last) % _U32 - 1)
        self.last = seq
        return gap
