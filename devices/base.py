"""Core model: `Sample`, `ChannelStore` and the supervised `Device` base class.

A device runs one thread. The thread connects, reads wire bytes, decodes them
into samples and hands them to the store (latest value per channel) and to any
listeners (the recorder). Every exception of the adapter stops at the thread's
supervision boundary: it is counted, the device is marked lost, and the
connection is retried with exponential backoff. The consumer (the render loop)
only ever calls `ChannelStore.snapshot()`, which takes one short lock.

The store's cost is what changed, not what was ever seen: its values are a
persistent map (`immutables.Map`, a hash array mapped trie), so a snapshot
shares them instead of copying them (O(1) for the values, O(channels written
since the last snapshot) for the arrivals), and a write costs O(log n).
Any sender on a network can invent channel names, so a device holds at most
`max_channels` distinct names (default 4096, ``?max_channels=`` in its URL):
samples on further new names are refused, counted (``channels_refused``) and
reported once. Channels of such a device that were written `retire_after`
seconds ago or longer (the show's store: 30 s) are retired (dropped from the
store) by a sweep that looks at 64 of them per snapshot, except those the show
reads (`ChannelStore.keep`): a mapped channel keeps its last value and its
stale/lost state however long it is quiet.

Permanent failures are told from transient ones: an adapter raises
`DeviceFailed` when its URL can never open (a path that does not exist at
start, a file of the wrong format, an address in use at start, a MIDI port
missing at start); the device then ends ``failed`` with a one-line
`failure` and is not retried. Everything else (an unplugged pty, a sender gone,
a port that disappears after it was open) is ``lost`` and retried.
`wait_connected(timeout)` waits for the first outcome.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Iterable, NamedTuple, Union

from immutables import Map

from .errors import DeviceFailed, DeviceLost, EndOfStream

log = logging.getLogger("mimesys.devices")

MAX_CHANNELS = 4096
"""Distinct channel names a device holds at most (``?max_channels=``); new names past it are refused."""
RETIRE_AFTER = 30.0
"""Seconds after its last sample when a channel of a limited device that the show does not read is retired."""
_SWEEP = 64  # channels a snapshot looks at for retirement at most (a sweep round all of them, 64 a frame)

Value = Union[float, tuple]
"""A sample value: a float, or a tuple of floats (a vector)."""


class Sample(NamedTuple):
    """One value on one channel.

    channel : name within its device (``index``, ``cc.1.7``, ``Head.qx``); the
              store prefixes the device alias (``glove.index``).
    value : float, or tuple of floats for a vector.
    host_ns : arrival time, ``time.monotonic_ns()`` of this host (ns).
    device_time : the device's own timestamp in seconds, when it sends one.
    """

    channel: str
    value: Value
    host_ns: int = 0
    device_time: float | None = None


class Entry(NamedTuple):
    """The latest state of one channel: value, host time (ns) and a global sequence number."""

    value: Value
    host_ns: int
    seq: int


@dataclass(frozen=True)
class Snapshot:
    """A consistent view of the store at one instant (for one render frame), immutable.

    values : ``{"alias.channel": Entry}``, a read-only mapping (an `immutables.Map` shared with the
             store, not a copy: later writes never show through).
    seq : the store's sequence number when the copy was taken.
    taken_ns : monotonic time of the copy (ns).
    arrivals : (a stamping store) the receive stamps (monotonic ns) of the datagrams and reads whose
               samples entered since the previous snapshot and are still the latest of some channel
               here: each read this frame uses, once (latency: ``taken_ns - arrival``).
    """

    values: dict
    seq: int
    taken_ns: int
    _device_last: dict = field(repr=False, default_factory=dict)
    _stale_after: dict = field(repr=False, default_factory=dict)
    _lost: frozenset = field(repr=False, default=frozenset())
    arrivals: tuple = field(repr=False, default=())
    _names: dict = field(repr=False, default_factory=dict)

    def channels(self, alias: str):
        """The full names (``alias.channel``) held for `alias`, in no particular order (O(that alias's names),
        never O(every name held))."""
        if not self._names and self.values:  # a snapshot built by hand, without the per-alias index
            prefix = alias + "."
            return [n for n in self.values if n.startswith(prefix)]
        names = self._names.get(alias)
        return () if names is None else names.keys()

    def value(self, name: str, default: Value = 0.0) -> Value:
        entry = self.values.get(name)
        return default if entry is None else entry.value

    def stale(self, name: str) -> bool:
        """True when the channel's device is lost, or sent nothing for longer than its `stale_after`."""
        alias = name.split(".", 1)[0]
        if alias in self._lost:
            return True
        last = self._device_last.get(alias)
        limit = self._stale_after.get(alias)
        if last is None:
            return True
        return limit is not None and self.taken_ns - last > limit


class ChannelStore:
    """Thread-safe latest value + timestamp + sequence number per channel.

    Writers (device threads) call `update`; the render loop calls `snapshot`, which shares the
    persistent map of values under one short lock (see the module docstring). A batch passed
    to one `update` call (an OSC bundle, a VMC Apply) becomes visible atomically.
    """

    def __init__(self, clock: Callable[[], int] = time.monotonic_ns, stamp: bool = False,
                 retire_after: float | None = None) -> None:
        """clock : the time (ns) snapshots are taken at; a virtual clock for offline replays.
        stamp : restamp every sample's ``host_ns`` with `clock` under the store's lock as it
                enters (the show's store). Then a sample is in a snapshot exactly when its
                stamp is <= the snapshot's ``taken_ns``, so a take replayed on a virtual
                clock sees, frame for frame, the samples the live show saw. The stamp the
                sample came with (its adapter's receive stamp: when the datagram reached
                the socket, when the serial read returned) is kept apart, per channel, for
                the next snapshot's `Snapshot.arrivals`; it never enters a take.
        retire_after : seconds (on `clock`) after its last sample when a channel of an alias with a
                limit (`set_max_channels`) that is not kept (`keep`) is retired; None (the default):
                never. The show's store retires after `RETIRE_AFTER` and keeps what its mapping reads.
        """
        self.clock = clock
        self.stamp = stamp
        self._last_taken = -1
        self._lock = threading.Lock()
        self._values: Map = Map()
        self._names: dict[str, Map] = {}  # alias -> Map of its full names (to None)
        self._seq = 0
        self._device_last: dict[str, int] = {}
        self._stale_after: dict[str, int] = {}
        self._lost: set[str] = set()
        self._arrivals: dict[str, int] = {}  # channel -> receive stamp of its newest sample, since the last snapshot
        self._limit: dict[str, int] = {}
        self._refused: dict[str, int] = {}
        self._retire_ns = None if retire_after is None else int(retire_after * 1e9)
        self._sweep: deque[str] = deque()  # limited aliases' channels, in the order the retirement sweep visits
        self._keep: frozenset = frozenset()
        self.retired = 0
        """Channels retired so far."""

    def set_lost(self, alias: str, lost: bool) -> None:
        """Mark every channel of `alias` stale while its device is lost (values are kept)."""
        with self._lock:
            (self._lost.add if lost else self._lost.discard)(alias)

    def set_stale_after(self, alias: str, seconds: float | None) -> None:
        """Mark `alias`'s channels stale after `seconds` without a sample (None: never)."""
        with self._lock:
            if seconds is None:
                self._stale_after.pop(alias, None)
            else:
                self._stale_after[alias] = int(seconds * 1e9)

    def set_max_channels(self, alias: str, n: int | None) -> None:
        """Hold at most `n` distinct names of `alias` (None: no limit, and its channels are never retired)."""
        with self._lock:
            if n is None:
                self._limit.pop(alias, None)
            else:
                self._limit[alias] = int(n)

    def keep(self, names: Iterable[str]) -> None:
        """The full names the show reads (its mapping's inputs): never retired, however long quiet."""
        with self._lock:
            self._keep = frozenset(names)

    def refused(self, alias: str) -> int:
        """Samples of `alias` refused for being on a new name past its limit."""
        return self._refused.get(alias, 0)

    def count(self, alias: str) -> int:
        """Distinct names of `alias` held now."""
        names = self._names.get(alias)
        return 0 if names is None else len(names)

    def update(self, alias: str, samples: Iterable[Sample]) -> list:
        """Apply a batch of samples of device `alias` atomically; returns the batch as stored
        (restamped when the store stamps; without the samples refused on new names past the limit)."""
        with self._lock:
            seq = self._seq
            limit = self._limit.get(alias)
            names = self._names.get(alias)
            if names is None:
                names = self._names[alias] = Map()
            new = None  # the alias's names, while this batch adds some
            values = self._values.mutate()
            held, refused = len(names), 0
            # stamp: strictly after the last snapshot, so inclusion <=> stamp <= taken_ns
            now = max(self.clock(), self._last_taken + 1) if self.stamp else 0
            arrivals = self._arrivals
            stored = []
            last = None
            for s in samples:
                name = f"{alias}.{s.channel}"
                if name not in (names if new is None else new):
                    if limit is not None:
                        if held >= limit:
                            refused += 1
                            continue
                        self._sweep.append(name)
                    if new is None:
                        new = names.mutate()
                    new[name] = None
                    held += 1
                seq += 1
                if self.stamp:
                    if s.host_ns > 0:  # a receive stamp (0: none, e.g. a window key)
                        arrivals[name] = s.host_ns
                    values[name] = Entry(s.value, now, seq)
                    s = s._replace(host_ns=now)
                    last = now
                else:
                    values[name] = Entry(s.value, s.host_ns, seq)
                    last = s.host_ns
                stored.append(s)
            self._values = values.finish()
            if new is not None:
                self._names[alias] = new.finish()
            self._seq = seq
            if last is not None:
                self._device_last[alias] = last
            if refused:
                self._refused[alias] = self._refused.get(alias, 0) + refused
        return stored

    def _retire(self, now: int) -> None:
        """Look at the next `_SWEEP` channels of limited aliases: retire those whose last sample is
        `retire_after` old or older and that the show does not read (under the lock)."""
        sweep, keep, cut, values = self._sweep, self._keep, now - self._retire_ns, self._values
        out = None
        for _ in range(min(_SWEEP, len(sweep))):
            name = sweep.popleft()
            e = values.get(name)
            if e is None:
                continue
            if e.host_ns > cut or name in keep:
                sweep.append(name)  # looked at again a sweep later
                continue
            if out is None:
                out = values.mutate()
            del out[name]
            alias = name.partition(".")[0]
            self._names[alias] = self._names[alias].delete(name)
            self._arrivals.pop(name, None)
            self.retired += 1
        if out is not None:
            self._values = out.finish()

    def snapshot(self) -> Snapshot:
        with self._lock:
            taken = self._last_taken = self.clock()
            if self._sweep and self._retire_ns is not None:
                self._retire(taken)
            arrivals = ()
            if self._arrivals:
                arrivals = tuple(set(self._arrivals.values()))
                self._arrivals = {}
            return Snapshot(self._values, self._seq, taken, dict(self._device_last), dict(self._stale_after),
                            frozenset(self._lost), arrivals, dict(self._names))

    def get(self, name: str) -> Entry | None:
        return self._values.get(name)

    def channels(self) -> list[str]:
        return sorted(self._values)

    @property
    def seq(self) -> int:
        return self._seq


class DeviceState(str, enum.Enum):
    OPENING = "opening"
    LIVE = "live"
    STALE = "stale"
    LOST = "lost"
    ENDED = "ended"
    FAILED = "failed"
    """The URL can never open (see `DeviceFailed`): not retried; `Device.failure` says why."""
    CLOSED = "closed"


@dataclass
class Counters:
    """Per-device counters, written by the device thread only."""

    samples: int = 0
    bytes: int = 0
    parse_errors: int = 0
    dropped_bytes: int = 0
    reconnects: int = 0
    errors: int = 0
    listener_errors: int = 0
    nonfinite: int = 0
    """Values dropped for being NaN or infinite (by the decoder, or at the store's door)."""
    channels: int = 0
    """Distinct channel names held in the store, as of the device's last batch (`ChannelStore.count` is live)."""
    channels_refused: int = 0
    """Samples refused for being on a new name past `Device.max_channels` (a sender inventing names)."""


def finite(value: Value) -> bool:
    """True when a sample value (a float or a tuple of floats) holds no NaN or infinity
    (False for anything that is no number at all: it cannot be stored either)."""
    try:
        if isinstance(value, tuple):
            return all(map(math.isfinite, value))
        return math.isfinite(value)
    except TypeError:
        return False


Listener = Callable[[str, list], None]
"""``listener(alias, samples)``, called on the device thread after each batch."""


class Device:
    """Base class of every adapter.

    Subclasses implement `_connect` (raise to retry; raise `DeviceFailed` when
    retrying cannot help), `_read` (return a list of samples, waiting at most
    ~0.1 s; raise `DeviceLost` on loss, `EndOfStream` when a finite source is
    done) and `_disconnect`. `open()`/`close()` are idempotent; the device is a
    context manager. `failure` holds the one-line reason of a ``failed`` device.

    url : the URL it was opened from. alias : prefix of its channels in the store.
    stale_after : seconds without a sample before the state reads ``stale``.
    max_channels : distinct channel names held at most (None: no limit); samples on further new
                   names are refused, counted in ``counters.channels_refused`` and reported once.
    retry_min, retry_max : reconnect backoff bounds (s).
    """

    scheme = "?"
    decoder = None
    """The adapter's byte decoder, if it has one: its error and non-finite counts become the device's."""

    def __init__(self, url: str, alias: str | None = None, store: ChannelStore | None = None,
                 stale_after: float = 1.0, retry_min: float = 0.05, retry_max: float = 2.0,
                 max_channels: int | None = MAX_CHANNELS) -> None:
        self.url = url
        self.max_channels = max_channels
        self.alias = alias or self.scheme
        self.store = store if store is not None else ChannelStore()
        self.stale_after = stale_after
        self.retry_min = retry_min
        self.retry_max = retry_max
        self.counters = Counters()
        self.last_error: str | None = None
        self.failure: str | None = None
        self.first_sample_ns: int | None = None
        self.last_sample_ns: int | None = None
        self._listeners: list[Listener] = []
        self._state = DeviceState.CLOSED
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._outcome = threading.Event()  # set at the first live / lost / failed / ended
        self._connected_once = False
        self._live_since = 0
        self._last_log = 0.0
        self._nonfinite_emit = 0

    # -- public API ---------------------------------------------------------
    def subscribe(self, listener: Listener) -> None:
        """Call `listener(alias, samples)` for every batch (on the device thread)."""
        self._listeners.append(listener)

    def open(self) -> "Device":
        with self._lock:
            if self._thread is not None:
                return self
            self._stop.clear()
            self._outcome.clear()
            self._state = DeviceState.OPENING
            self.store.set_stale_after(self.alias, self.stale_after)
            self.store.set_max_channels(self.alias, self.max_channels)
            self._thread = threading.Thread(target=self._run, name=f"device-{self.alias}", daemon=True)
            self._thread.start()
        return self

    def close(self, timeout: float = 2.0) -> None:
        with self._lock:
            thread, self._thread = self._thread, None
            if thread is None:
                return
            self._stop.set()
        self._interrupt()
        thread.join(timeout)
        self._state = DeviceState.CLOSED
        self._outcome.set()

    def wait_connected(self, timeout: float | None = None) -> DeviceState:
        """Wait (at most `timeout` s) for the first outcome of `open()`; return the state then.

        ``live`` (or ``stale``): connected; ``failed``: never will be (see `failure`);
        ``lost``: the first try failed and is being retried; ``ended``: a finite source
        already finished; ``opening``: still trying when the time ran out.
        """
        if self._thread is not None:
            self._outcome.wait(timeout)
        return self.state

    def wait_ended(self, timeout: float | None = None) -> bool:
        """Block until a finite source has ended (or the device closed); True if it did."""
        thread = self._thread
        if thread is None:
            return True
        thread.join(timeout)
        return not thread.is_alive()

    @property
    def state(self) -> DeviceState:
        st = self._state
        if st is DeviceState.LIVE and self.stale_after is not None:
            last = self.last_sample_ns or self._live_since
            if time.monotonic_ns() - last > self.stale_after * 1e9:
                return DeviceState.STALE
        return st

    def channels(self) -> list[str]:
        """Channel names this device produces (without the alias), where known in advance."""
        return []

    def __enter__(self) -> "Device":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.alias}={self.url} {self.state.value}>"

    # -- subclass hooks -----------------------------------------------------
    def _connect(self) -> None:
        """Open the transport and do the protocol's handshake. Raise to retry later."""

    def _read(self) -> list:
        """Return new samples; wait at most ~0.1 s when none are there."""
        raise NotImplementedError

    def _disconnect(self) -> None:
        """Release the transport. Called after every connection, also after errors."""

    def _interrupt(self) -> None:
        """Wake a blocked `_read` (close() calls it from another thread)."""

    # -- supervision ----------------------------------------------------------
    def _emit(self, samples: list, alias: str | None = None) -> None:
        """Hand a batch to the store and the listeners (device thread only)."""
        if not samples:
            return
        alias = alias or self.alias
        c = self.counters
        clean = [s for s in samples if finite(s.value)]
        if len(clean) != len(samples):  # NaN/inf never reach the store or a take (strict JSON has none)
            self._nonfinite_emit += len(samples) - len(clean)
            self._sync_counts()
            samples = clean
            if not samples:
                return
        c.samples += len(samples)
        t = samples[-1].host_ns
        if self.first_sample_ns is None:
            self.first_sample_ns = samples[0].host_ns
        self.last_sample_ns = t
        samples = self.store.update(alias, samples)
        if alias == self.alias:
            c.channels = self.store.count(alias)
            refused = self.store.refused(alias)
            if refused != c.channels_refused:
                if not c.channels_refused:  # once: a sender inventing names does not flood the log either
                    log.warning("%s: more than %d distinct channel names; samples on new names are refused "
                                "(counted as channels_refused; ?max_channels=N raises the limit)",
                                self.alias, self.max_channels)
                c.channels_refused = refused
        if not samples:
            return
        for listener in self._listeners:
            try:
                listener(alias, samples)
            except Exception as exc:  # a listener never stops the device
                c.listener_errors += 1
                self._log_limited("listener failed: %r", exc)

    def _run(self) -> None:
        delay = self.retry_min
        while not self._stop.is_set():
            ended = failed = False
            try:
                self._connect()
                if self._connected_once:
                    self.counters.reconnects += 1
                self._connected_once = True
                self._live_since = time.monotonic_ns()
                self._state = DeviceState.LIVE
                self.store.set_lost(self.alias, False)
                self._outcome.set()
                delay = self.retry_min
                while not self._stop.is_set():
                    samples = self._read()
                    if self.decoder is not None:
                        self._sync_counts()
                    if samples:
                        self._emit(samples)
            except EndOfStream:
                ended = True
            except DeviceFailed as exc:  # retrying cannot help: say why once, and stop
                failed = True
                self.counters.errors += 1
                self.failure = self.last_error = str(exc)
                self._state = DeviceState.FAILED
                self.store.set_lost(self.alias, True)
                log.info("%s failed: %s", self.alias, self.failure)  # the caller reports it (record, show)
            except Exception as exc:  # supervision boundary: never reaches the consumer
                self.counters.errors += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
                if not self._stop.is_set():
                    self._state = DeviceState.LOST
                    self.store.set_lost(self.alias, True)
                    self._log_limited("%s lost: %s", self.alias, self.last_error)
                self._outcome.set()
            finally:
                try:
                    self._disconnect()
                except Exception as exc:
                    self.counters.errors += 1
                    self._log_limited("%s disconnect failed: %r", self.alias, exc)
            if ended:
                self._state = DeviceState.ENDED
                self._outcome.set()
                return
            if failed:
                self._outcome.set()
                return
            if self._stop.wait(delay):
                break
            delay = min(delay * 2, self.retry_max)

    def _sync_counts(self) -> None:
        c, dec = self.counters, self.decoder
        c.nonfinite = self._nonfinite_emit + (getattr(dec, "nonfinite", 0) if dec is not None else 0)
        if dec is not None:
            c.parse_errors = dec.errors

    def _log_limited(self, fmt: str, *args) -> None:
        now = time.monotonic()
        if now - self._last_log > 5.0:  # at most one line per 5 s per device
            self._last_log = now
            log.warning(fmt, *args)


__all__ = ["Sample", "Entry", "Snapshot", "ChannelStore", "DeviceState", "Counters", "Device",
           "DeviceFailed", "DeviceLost", "EndOfStream", "finite"]
