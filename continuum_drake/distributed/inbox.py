"""Where a channel's datagrams wait for their ``MessageReceiver``: ``DatagramInbox`` (two bounded
queues, the peer's and everything else, so that a flood sheds the attacker's datagrams before
the peer's) and ``ChannelReader`` (a thread that reads a udpm channel into an inbox as fast as
datagrams come)."""

import threading
import weakref
from collections import deque
from collections.abc import Callable

from continuum_drake.validation import require_int


class DatagramInbox:
    """The datagrams of one channel waiting to be checked, each stamped with its arrival on
    ``clock`` [s]. ``from_peer(raw)`` sorts them into two queues: the peer's (a message that can
    be the peer's: ``MessageVerifier.from_peer``) and the rest. Each queue sheds its oldest
    datagram when full (``peer_capacity``, ``foreign_capacity``) and counts it (``shed_peer``,
    ``shed_foreign``), so foreign datagrams never displace the peer's. ``take`` gives the peer's
    first. Safe to fill from one thread and take from another."""

    def __init__(
        self,
        from_peer: Callable[[bytes], bool],
        clock: Callable[[], float],
        peer_capacity: int = 1024,
        foreign_capacity: int = 8192,
    ) -> None:
        require_int("peer_capacity", peer_capacity, 1)
        require_int("foreign_capacity", foreign_capacity, 1)
        self.from_peer, self.clock = from_peer, clock
        self.peer_capacity, self.foreign_capacity = int(peer_capacity), int(foreign_capacity)
        self._peer, self._foreign = deque(), deque()
        self._lock = threading.Lock()
        self._arrived = threading.Event()
        self.shed_peer = 0
        """The peer's datagrams shed (its own queue was full: it sent more than the receiver
        took)."""
        self.shed_foreign = 0
        """Other datagrams shed (a flood beyond ``foreign_capacity`` waiting)."""

    def put(self, raw: bytes) -> None:
        """Stamp ``raw`` with its arrival and queue it (shedding the oldest of its queue when
        full)."""
        arrival = self.clock()
        peer = self.from_peer(raw)
        with self._lock:
            queue, capacity = (
                (self._peer, self.peer_capacity) if peer else (self._foreign, self.foreign_capacity)
            )
            if len(queue) >= capacity:
                queue.popleft()
                if peer:
                    self.shed_peer += 1
                else:
                    self.shed_foreign += 1
            queue.append((arrival, raw))
        self._arrived.set()

    def take(self, limit: int) -> list[tuple[float, bytes]]:
        """At most ``limit`` (arrival, raw) pairs, the peer's before the rest, each queue in
        arrival order."""
        taken = []
        with self._lock:
            for queue in (self._peer, self._foreign):
                while queue and len(taken) < limit:
                    taken.append(queue.popleft())
            if not (self._peer or self._foreign):
                self._arrived.clear()
        return taken

    @property
    def waiting(self) -> int:
        """Datagrams queued."""
        with self._lock:
            return len(self._peer) + len(self._foreign)

    def wait(self, timeout: float) -> bool:
        """Block until a datagram is queued or ``timeout`` [s] has passed; whether one is."""
        return self._arrived.wait(max(0.0, timeout))


class ChannelReader:
    """Reads ``channel`` of the udpm LCM ``url`` into ``inbox`` on a daemon thread, through the
    lcm package's own instance: Drake's ``DrakeLcm`` keeps one waiting datagram per subscription
    between ``HandleSubscriptions`` calls (4 of 5 commands sent back to back were lost). The
    thread blocks in LCM without Python's lock between datagrams and stops at ``close()`` or
    once ``owner`` (held weakly: the receiver) is gone."""

    POLL_MS = 100
    """How often the thread looks whether it should stop [ms]."""

    def __init__(self, url: str, channel: str, inbox: DatagramInbox, owner: object) -> None:
        import lcm as lcm_package

        self._lcm = lcm_package.LCM(url)
        subscription = self._lcm.subscribe(channel, lambda _, raw: inbox.put(raw))
        subscription.set_queue_capacity(inbox.foreign_capacity + inbox.peer_capacity)
        self._stop = threading.Event()
        owner_ref = weakref.ref(owner)
        self._thread = threading.Thread(
            target=self._read, args=(self._lcm, self._stop, owner_ref), daemon=True
        )
        self._thread.name = f"lcm reader {channel}"
        self._thread.start()

    @staticmethod
    def _read(lcm, stop, owner_ref):
        while not stop.is_set() and owner_ref() is not None:
            lcm.handle_timeout(ChannelReader.POLL_MS)

    def close(self) -> None:
        """Stop the thread (within ``POLL_MS``) and wait for it."""
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join()
