"""EOMARL_LINK_RESET: the ground's signed command that recovers a link (signing streams, decision floor)."""

from __future__ import annotations

from dataclasses import dataclass

from interfaces.mavlink.dialect import LinkResetFlags
from interfaces.mavlink.errors import CodecError
from interfaces.mavlink.generated import eomarl as mavlink

_U32 = 1 << 32


@dataclass(frozen=True)
class LinkReset:
    """What to reset on satellite ``sat_id`` (see EOMARL_LINK_RESET_FLAGS)."""

    sat_id: int
    flags: LinkResetFlags
    decision_seq_floor: int = 0
    """With SEQUENCE (and not SEQUENCE_CLEAR): the new last answered decision_seq."""

    def __post_init__(self) -> None:
        if not 0 <= int(self.sat_id) <= 255:
            raise CodecError(f"link reset: sat_id must be in [0, 255], got {self.sat_id!r}")
        if not 0 <= int(self.flags) <= int(LinkResetFlags(7)) or not self.flags:
            raise CodecError(f"link reset: flags must be a non-empty combination of {list(LinkResetFlags)}")
        if not 0 <= int(self.decision_seq_floor) < _U32:
            raise CodecError(f"link reset: decision_seq_floor must be a uint32, got {self.decision_seq_floor!r}")

    @property
    def floor(self) -> int | None:
        """The decision floor to set (None: cleared); only meaningful with SEQUENCE."""
        return None if LinkResetFlags.SEQUENCE_CLEAR in self.flags else int(self.decision_seq_floor)


def link_reset_message(
    reset: LinkReset, *, target_system: int, target_component: int
) -> mavlink.MAVLink_eomarl_link_reset_message:
    """Build the EOMARL_LINK_RESET for ``reset`` addressed to one runtime."""
    return mavlink.MAVLink_eomarl_link_reset_message(
        int(target_system), int(target_component), int(reset.sat_id), int(reset.flags), int(reset.decision_seq_floor)
    )


def parse_link_reset(msg: mavlink.MAVLink_message) -> LinkReset:
    """Decode a received EOMARL_LINK_RESET. Raises CodecError for a wrong type or unknown flags."""
    if not isinstance(msg, mavlink.MAVLink_eomarl_link_reset_message):
        raise CodecError(f"expected EOMARL_LINK_RESET, got {msg.get_type()}")
    try:
        flags = LinkResetFlags(int(msg.flags))
    except ValueError:
        raise CodecError(f"EOMARL_LINK_RESET: unknown flags {int(msg.flags):#x}") from None
    return LinkReset(int(msg.sat_id), flags, int(msg.decision_seq_floor))
