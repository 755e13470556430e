"""Answers to our MAV_CMD_SET_MESSAGE_INTERVAL requests: counted per request round and
judged once ``ACK_TIMEOUT_S`` has passed (docs/service.md, "Streams")."""

from __future__ import annotations

import logging
from typing import Optional

log = logging.getLogger("companion.service")

ACK_TIMEOUT_S = 2.0


class IntervalAcks:
    """COMMAND_ACKs of one round of SET_MESSAGE_INTERVAL requests."""

    def __init__(self) -> None:
        self.deadline: Optional[float] = None
        self.sent = self.accepted = self.refused = 0

    def sent_round(self, count: int, sent_at: float) -> None:
        self.sent, self.accepted, self.refused = count, 0, 0
        self.deadline = sent_at + ACK_TIMEOUT_S

    def on_ack(self, msg, mavlink) -> None:
        if msg.command != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return
        if msg.result == mavlink.MAV_RESULT_ACCEPTED:
            self.accepted += 1
        else:
            self.refused += 1

    def needs_fallback(self, now: float, backlog: bool) -> bool:
        """Once per round, after the timeout: True when any request was refused or none
        was accepted. While input is still queued (``backlog``) and nothing was refused,
        the answers may be in it, so the verdict waits up to one more timeout for it."""
        if self.deadline is None or now < self.deadline:
            return False
        if backlog and not self.refused and now < self.deadline + ACK_TIMEOUT_S:
            return False  # (a refusal already decides it)
        self.deadline = None
        log.info("SET_MESSAGE_INTERVAL: %d accepted, %d refused, %d unanswered", self.accepted,
                 self.refused, max(0, self.sent - self.accepted - self.refused))
        return not (self.accepted and not self.refused)
