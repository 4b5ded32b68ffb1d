"""Decision sequence numbers: which ``decision_seq`` may still be answered (uint32 serial numbers)."""

from __future__ import annotations

_U32 = 1 << 32
_HALF = 1 << 31


def serial_newer(a: int, b: int) -> bool:
    """True when uint32 ``a`` comes after ``b`` (RFC 1982 serial-number arithmetic)."""
    d = (a - b) % _U32
    return 0 < d < _HALF


class SequenceGuard:
    """The floor of answered decisions: only a request a little newer than the last answered is served.

    A request not newer than the floor is a ``duplicate`` or ``out_of_order``; one more than
    ``max_jump`` ahead is ``too_far_ahead`` (one forged or corrupt request could otherwise move
    the floor half the sequence space ahead and silence the genuine peer for good). The ground
    moves the floor explicitly with :meth:`reset` (EOMARL_LINK_RESET).

    Args:
        last: the last decision answered (None: none yet), e.g. from the state file.
        max_jump: the largest forward step accepted (1 .. 2^31 - 1).
    """

    def __init__(self, last: int | None = None, *, max_jump: int = _HALF - 1) -> None:
        if not 1 <= int(max_jump) < _HALF:
            raise ValueError(f"max_jump must be in [1, 2^31 - 1], got {max_jump!r}")
        self.last: int | None = last
        self.max_jump = int(max_jump)

    def verdict(self, seq: int) -> str | None:
        """None when ``seq`` may be answered, else the refusal reason."""
        if self.last is None:
            return None
        d = (seq - self.last) % _U32
        if d == 0:
            return "duplicate"
        if d >= _HALF:
            return "out_of_order"
        return None if d <= self.max_jump else "too_far_ahead"

    def reset(self, floor: int | None) -> None:
        """Set the floor (None: no floor, the next request of any value is served)."""
        self.last = None if floor is None else int(floor) % _U32

    def advance(self, seq: int) -> int:
        """Record ``seq`` as answered; return how many sequence numbers were skipped since the last."""
        gap = 0 if self.last is None else max(0, (seq - self.last) % _U32 - 1)
        self.last = seq
        return gap
