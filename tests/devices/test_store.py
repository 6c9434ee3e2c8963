"""The channel store whose cost is what changed: snapshots share its values instead of copying them, a
device holds at most `max_channels` distinct names (refused ones counted, reported once), channels quiet
for long are retired unless the show reads them."""

from __future__ import annotations

import logging
import tracemalloc

import pytest

from devices.base import ChannelStore, Device, Sample


class _Clock:
    def __init__(self) -> None:
        self.t = 1_000_000_000

    def __call__(self) -> int:
        return self.t


def test_a_snapshot_never_copies_the_channels_that_did_not_change():
    """Catches: a snapshot that copies every channel ever seen (200k names sent once cost every later
    frame a 200k-entry copy), or one that shares the values but lets later writes show through."""
    store = ChannelStore(stamp=True)
    n = 100_000
    for k in range(0, n, 1000):
        store.update("d", [Sample(f"c{i}", 0.5, 1) for i in range(k, k + 1000)])
    first = store.snapshot()
    store.update("d", [Sample(f"c{i}", 0.25, 7) for i in range(50)])  # 50 written since the last frame
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    snap = store.snapshot()
    grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(before, "filename"))
    tracemalloc.stop()
    # a dict copy of 100k entries is ~5 MB; what a snapshot allocates must not depend on what is held
    assert grown < 64_000, grown
    assert len(snap.values) == n and snap.value("d.c3") == 0.25 and snap.value("d.c50") == 0.5
    assert first.value("d.c3") == 0.5  # the earlier snapshot is unchanged by the writes after it
    assert snap.arrivals == (7,)  # the arrivals are this frame's only
    store.update("d", [Sample("c3", 0.125)])
    assert snap.value("d.c3") == 0.25 and store.snapshot().value("d.c3") == 0.125
    assert sorted(snap.channels("d"))[:3] == ["d.c0", "d.c1", "d.c10"]
    assert list(snap.channels("nobody")) == []


def test_a_device_holds_at_most_its_limit_of_names_and_counts_the_rest():
    """Catches: a store that takes every new name a sender invents (memory without bound), one that
    refuses updates of names it already holds once full, or refusals that are not counted."""
    store = ChannelStore(stamp=True)
    store.set_max_channels("d", 10)
    stored = store.update("d", [Sample(f"n{i}", float(i)) for i in range(25)])
    assert [s.channel for s in stored] == [f"n{i}" for i in range(10)]  # what a take records: what is held
    assert store.count("d") == 10 and store.refused("d") == 15
    stored = store.update("d", [Sample("n3", 9.0), Sample("new", 1.0), Sample("n3", 10.0)])
    assert [s.value for s in stored] == [9.0, 10.0]
    assert store.snapshot().value("d.n3") == 10.0
    assert store.refused("d") == 16
    store.update("e", [Sample(f"n{i}", 0.0) for i in range(50)])  # no limit set: another alias holds all
    assert store.count("e") == 50 and store.refused("e") == 0


def test_quiet_channels_are_retired_but_never_those_the_show_reads():
    """Catches: names sent once held for ever (they cost memory and every full scan for good), a
    retirement that drops a mapped channel (its last value lost, the motion released), or one that
    changes a kept channel's stamp, sequence number or stale/lost state (its age would change)."""
    clock = _Clock()
    store = ChannelStore(clock=clock, stamp=True, retire_after=2.0)
    plain = ChannelStore(clock=clock, stamp=True)  # the same writes, never retired: what a kept channel must read
    for st in (store, plain):
        st.set_max_channels("face", 4096)
        st.set_stale_after("face", 1.0)
    store.keep({"face.jawOpen", "ctl.mute.face"})
    kept = ("face.jawOpen", "ctl.mute.face")

    def both(op, *args):
        for st in (store, plain):
            getattr(st, op)(*args)

    def same(snap, ref):
        for name in kept:
            assert snap.values[name] == ref.values[name]  # value, stamp and sequence number
            assert snap.stale(name) == ref.stale(name)

    both("update", "face", [Sample("jawOpen", 0.7)] + [Sample(f"Flood{i}", 0.5) for i in range(1000)])
    both("update", "ctl", [Sample("mute.face", 1.0)])  # no limit: never retired
    same(store.snapshot(), plain.snapshot())
    clock.t += 1_500_000_000
    both("update", "face", [Sample("Flood7", 0.25)])  # written again: not retired with the others
    clock.t += 1_000_000_000  # 2.5 s after the flood
    snaps = [store.snapshot() for _ in range(20)]  # retirement is spread over frames (64 looked at a call)
    snap = snaps[-1]
    assert sorted(snap.channels("face")) == ["face.Flood7", "face.jawOpen"]
    assert store.count("face") == 2 and store.retired == 999
    same(snap, plain.snapshot())
    assert not snap.stale("face.jawOpen")  # its device sent 1 s ago: live, though jawOpen is 2.5 s quiet
    clock.t += 10_000_000_000
    for _ in range(3):
        store.snapshot()
    snap = store.snapshot()
    assert sorted(snap.channels("face")) == ["face.jawOpen"]
    same(snap, plain.snapshot())
    assert snap.stale("face.jawOpen") and snap.value("face.jawOpen") == 0.7  # stale, its last value held
    both("set_lost", "face", True)
    same(store.snapshot(), plain.snapshot())
    store.update("face", [Sample("Flood3", 0.5)])  # a retired name may come back
    assert store.snapshot().value("face.Flood3") == 0.5 and store.count("face") == 2


class _Silent(Device):
    scheme = "silent"

    def _read(self) -> list:
        self._stop.wait(0.05)
        return []


def test_a_device_reports_its_refusals_once_and_counts_them(caplog):
    """Catches: a refusal logged per sample or per batch (a flood of names becomes a flood of log
    lines), or counters that do not say how many names a device holds and how many it refused."""
    store = ChannelStore(stamp=True)
    dev = _Silent("silent://", "s", store, max_channels=5)
    dev.open()
    try:
        with caplog.at_level(logging.WARNING, logger="mimesys.devices"):
            for k in range(20):
                dev._emit([Sample(f"n{k}.{i}", 0.5, 1) for i in range(3)])
        lines = [r.getMessage() for r in caplog.records if "distinct channel names" in r.getMessage()]
        assert len(lines) == 1 and "max_channels" in lines[0] and "s:" in lines[0], lines
        assert dev.counters.channels == 5 and dev.counters.channels_refused == 55
        assert dev.counters.samples == 60
    finally:
        dev.close()


def test_max_channels_is_an_option_of_every_device_url():
    """Catches: a limit that cannot be raised for a rig that really has more names, or a bad value
    (0, a word) that is taken instead of refused with the option's name."""
    import devices

    dev = devices.make("osc://127.0.0.1:0?max_channels=100000")
    assert dev.max_channels == 100000
    assert devices.make("vmc://127.0.0.1:0").max_channels == 4096
    for bad in ("0", "many"):
        with pytest.raises(ValueError, match="max_channels"):
            devices.make(f"osc://127.0.0.1:0?max_channels={bad}")


class _NoScan(dict):
    """Values that fail the test when anything walks all of them."""

    def __iter__(self):
        raise AssertionError("every channel walked")

    keys = items = values = __iter__


def test_the_frame_never_walks_every_channel_for_the_director_mutes():
    """Catches: the director-mute lookup (twice a frame) walking every name held, e.g. when no control
    message has come yet: 8k flooded names then cost each frame ~15 ms, for good."""
    import dataclasses

    from runtime.show.pipeline import WeightPipeline
    from runtime.show.mapping import parse_mapping

    store = ChannelStore(stamp=True)
    store.update("face", [Sample(f"Flood{i}", 0.5) for i in range(100)])
    snap = store.snapshot()
    blind = dataclasses.replace(snap, values=_NoScan(snap.values))
    text = '[devices]\nface = "vmc://127.0.0.1:0"\n[[motion]]\nname = "m0"\ninput = "face.Flood3"\n'
    pipe = WeightPipeline(parse_mapping(text, ["m0"]), ["m0"])
    assert pipe.muted(blind) == frozenset() and list(blind.channels("control")) == []
    store.update("control", [Sample("mute.face", 1.0), Sample("motion.m0", -1.0)])
    snap = store.snapshot()
    assert pipe.muted(dataclasses.replace(snap, values=_NoScan(snap.values))) == {"face"}
