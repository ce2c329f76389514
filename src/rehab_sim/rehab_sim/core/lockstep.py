"""Lock-step flow control of the observers of the per-tick stream (ROS-free).

In lock-step the driver steps as fast as the loop answers; the nodes that only observe
(metrics, recorder, UI) would fall behind and, once their 1000-message queues overflow,
lose samples. Each observer reports the newest state stamp it has processed
(``ObserverProgress``); :class:`ObserverWindow` tells the driver whether it may publish the
state stamped ``t``: yes while every live observer is within ``window`` of robot time.
An observer that has not reported for ``timeout`` of wall time (killed, hung) is not waited
for until it reports again; the driver says so once (:meth:`ObserverWindow.dropped`).
Time is passed in: robot stamps in ns, wall time in s of any monotonic clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ['ObserverWindow']


@dataclass
class _Observer:
    stamp_ns: int
    wall: float
    processed: int
    dropped: bool = False


@dataclass
class ObserverWindow:
    """The slowest live observer and whether the driver may run on (see the module doc)."""

    window_ns: int
    timeout: float
    observers: dict[str, _Observer] = field(default_factory=dict)

    def report(self, node: str, stamp_ns: int, processed: int, wall: float) -> None:
        """Observer ``node`` has processed states up to ``stamp_ns`` (ns), ``processed`` in
        all, reported at wall time ``wall`` (s)."""
        obs = self.observers.get(node)
        if obs is None or processed < obs.processed:   # new, or restarted
            self.observers[node] = _Observer(int(stamp_ns), wall, int(processed))
            return
        obs.stamp_ns = max(obs.stamp_ns, int(stamp_ns))
        obs.processed = int(processed)
        obs.wall = wall
        obs.dropped = False

    def reset(self) -> None:
        """The robot clock restarted (sim reset): forget what the observers reported."""
        self.observers.clear()

    def blocking(self, stamp_ns: int, wall: float) -> str:
        """The observer that the state stamped ``stamp_ns`` would run too far ahead of
        ('' = none: publish it)."""
        for node, obs in self.observers.items():
            if obs.dropped:
                continue
            if wall - obs.wall > self.timeout:
                obs.dropped = True
                continue
            if stamp_ns - obs.stamp_ns > self.window_ns:
                return node
        return ''

    def dropped(self) -> list[str]:
        """Observers not waited for (silent for longer than ``timeout``)."""
        return [n for n, o in self.observers.items() if o.dropped]
