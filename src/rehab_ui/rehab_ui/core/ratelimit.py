"""Token buckets: at most ``rate`` commands per second per client, bursts up to ``burst``.

Time is passed in (monotonic seconds); nothing here reads a clock.
"""

from __future__ import annotations

from collections import OrderedDict

__all__ = ['RateLimiter', 'TokenBucket']


class TokenBucket:
    """``burst`` tokens, refilled at ``rate`` per second; a command takes one."""

    def __init__(self, rate: float, burst: float, now: float) -> None:
        if not (rate > 0.0 and burst >= 1.0):
            raise ValueError(f'rate must be > 0 and burst >= 1, got {rate}, {burst}')
        self.rate = float(rate)
        self.burst = float(burst)
        self.tokens = float(burst)
        self.stamp = float(now)

    def allow(self, now: float, cost: float = 1.0) -> bool:
        """Take ``cost`` tokens at ``now`` if there are enough; False (nothing taken) if not."""
        elapsed = max(0.0, now - self.stamp)
        self.stamp = max(self.stamp, now)
        self.tokens = min(self.burst, self.tokens + elapsed * self.rate)
        if self.tokens + 1e-12 >= cost:
            self.tokens -= cost
            return True
        return False

    def retry_after(self, cost: float = 1.0) -> float:
        """Seconds until ``cost`` tokens are back (0 if they are there)."""
        return max(0.0, (cost - self.tokens) / self.rate)


class RateLimiter:
    """One :class:`TokenBucket` per key (client address, command class).

    At most ``max_keys`` buckets are kept, least recently used first out, so a client that
    changes its address cannot grow the table without bound.
    """

    def __init__(self, rate: float, burst: float, max_keys: int = 1024) -> None:
        TokenBucket(rate, burst, 0.0)  # validates the numbers once, here
        self.rate = float(rate)
        self.burst = float(burst)
        self.max_keys = int(max_keys)
        self._buckets: OrderedDict[str, TokenBucket] = OrderedDict()

    def allow(self, key: str, now: float) -> bool:
        bucket = self._buckets.get(key)
        if bucket is None:
            bucket = TokenBucket(self.rate, self.burst, now)
            self._buckets[key] = bucket
            while len(self._buckets) > self.max_keys:
                self._buckets.popitem(last=False)
        else:
            self._buckets.move_to_end(key)
        return bucket.allow(now)

    def retry_after(self, key: str) -> float:
        bucket = self._buckets.get(key)
        return 0.0 if bucket is None else bucket.retry_after()
