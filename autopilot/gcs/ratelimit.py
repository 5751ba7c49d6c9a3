"""A token bucket: at most ``rate`` events a second on average, ``burst`` at once.

For replies whose volume a requester controls (mission items sent for MISSION_REQUEST_INT): a
small request must not buy an unbounded stream of replies, least of all one sent to a forged
source address. A reply over the budget is not sent; the requester asks again after its
timeout, as it does for any lost datagram.
"""

from __future__ import annotations


class TokenBucket:
    def __init__(self, rate: float, burst: float) -> None:
        if not (rate > 0 and burst >= 1):
            raise ValueError(f"rate {rate} must be > 0 and burst {burst} >= 1")
        self.rate = rate
        self.burst = burst
        self._tokens = burst
        self._at: float | None = None
        self.refused = 0

    def take(self, now: float) -> bool:
        """Spend one token at time ``now`` (s, monotonic); False (counted) if none is left."""
        if self._at is not None:
            self._tokens = min(self.burst, self._tokens + (now - self._at) * self.rate)
        self._at = now
        if self._tokens >= 1:
            self._tokens -= 1
            return True
        self.refused += 1
        return False
