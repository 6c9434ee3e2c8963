"""Recording onto a disk that fills up: the take ends at its last good chunk, the recorder says so at
once, a continuation starts when there is room, and `mimesys record` fails loudly (exit 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from devices.base import Sample
from devices.errors import DeviceError
from devices.recording import Recorder
from tests.diskfull import fill, small_disk, wait_for

pytest.importorskip("mcap")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _mcap_values(path: str) -> list[float]:
    """Every sample value of channel "x", read with the mcap library's own reader (summary or not)."""
    from mcap.reader import make_reader

    out = []
    with open(path, "rb") as f:
        for _, _, msg in make_reader(f).iter_messages():
            out += [s["value"] for s in json.loads(msg.data)["samples"] if s["channel"] == "x"]
    return out


class Feeder:
    """A device thread writing x = 0, 1, 2, ... at about 1 kHz into the recorder."""

    def __init__(self, rec: Recorder):
        self.rec, self.n = rec, 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.stop.wait(0.001):
            self.rec.write("g", [Sample("x", float(self.n), time.monotonic_ns())])
            self.n += 1

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5)


def test_a_full_disk_ends_the_take_at_its_last_good_chunk_and_a_continuation_starts_when_there_is_room(tmp_path):
    """Catches: a write error leaving a torn chunk that later writes follow (the take unreadable from
    there on), a recorder that goes on saying it records, samples after the failure spliced into the
    take, and nothing recorded once the disk has room again (or a continuation without its channels
    or its link to the take it continues)."""
    from devices.take import read_take

    with small_disk(tmp_path / "disk") as disk:
        path, cont_path = str(disk / "take.mcap"), str(disk / "take.1.mcap")
        rec = Recorder(path, flush_interval=0.2, continue_after_failure=True, retry_interval=0.2)
        rec.add_device("g", "loop://g")
        with Feeder(rec) as feed:
            assert wait_for(lambda: os.path.getsize(path) > 4000, 20)  # chunks on disk
            filler = fill(disk)
            assert wait_for(lambda: not rec.recording, 10), "the recorder never noticed the full disk"
            failure = rec.failures[0]
            assert failure.startswith(f"recording to {path} failed at ") and "No space left on device" in failure
            assert "the take holds 0.0–" in failure
            before = _mcap_values(path)  # readable while the show goes on: ended, not torn
            n_failed = feed.n
            os.unlink(filler)
            assert wait_for(lambda: rec.recording, 10), "no continuation once the disk had room"
            assert rec.path == cont_path
            assert wait_for(lambda: feed.n > n_failed + 300, 10)
        with pytest.raises(DeviceError) as err:
            rec.close()
        total = feed.n
        first, cont = read_take(path), read_take(cont_path)
        assert _mcap_values(path) == before  # nothing written into the ended take afterwards
        after = _mcap_values(cont_path)
    assert failure in str(err.value) and f"continued in {cont_path}" in str(err.value)
    assert before and before == [float(i) for i in range(len(before))]  # every sample up to the cut, no gap
    k = int(after[0])
    assert len(before) < k < n_failed + 300 and after == [float(i) for i in range(k, total)]  # then all to the end
    assert first.complete and first.devices == {"g": "loop://g"}  # ended cleanly: Data End, Footer, magic
    assert first.metadata["mimesys.take.end"]["error"] == "No space left on device"
    assert cont.complete and cont.devices == {"g": "loop://g"}
    assert cont.metadata["mimesys.take"]["continues"] == "take.mcap"
    assert [p["complete"] for p in rec.parts] == [False, True] and rec.parts[0]["error"] == "No space left on device"
    assert rec.parts[0]["to_s"] <= rec.parts[1]["from_s"]


def test_a_full_disk_before_the_first_chunk_leaves_no_empty_take(tmp_path):
    """Catches: a take file that holds nothing (not even its header) left behind as if it were a take."""
    with small_disk(tmp_path / "disk") as disk:
        filler = fill(disk)
        path = str(disk / "take.mcap")
        rec = Recorder(path, flush_interval=0.2)
        rec.write("g", [Sample("x", 1.0, time.monotonic_ns())])
        assert wait_for(lambda: rec.failures, 10)
        assert not rec.recording and "the take holds nothing" in rec.failures[0]
        with pytest.raises(DeviceError, match="No space left on device"):
            rec.close()
        assert not os.path.exists(path)
        os.unlink(filler)


@pytest.mark.devices
def test_record_cli_on_a_full_disk_says_so_at_once_and_exits_2(tmp_path):
    """Catches: `mimesys record` counting the error silently, printing the usual summary and exiting 0."""
    with small_disk(tmp_path / "disk") as disk:
        path = str(disk / "take.mcap")
        proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "record", "--quiet", "--flush", "0.2",
                                 "--input", "g=sim://glove?rate=500", "-o", path],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
        reader.start()
        try:
            assert wait_for(lambda: os.path.exists(path) and os.path.getsize(path) > 4000, 30)
            filler = fill(disk)
            said = wait_for(lambda: [ln for ln in lines if "failed at" in ln], 10)
            assert said and "No space left on device" in said[0] and "not recording" in said[0]
            proc.send_signal(signal.SIGTERM)
            proc.wait(30)
            reader.join(10)  # stderr: read by that thread alone
            out = proc.stdout.read()
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 2, (out, lines)
        assert lines[-1].startswith(f"mimesys record: error: recording to {path} failed at ")
        assert f"kept {path}: 0.0–" in out and "samples from" not in out
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            assert sum(1 for _ in make_reader(f).iter_messages()) > 10
        os.unlink(filler)


def test_a_take_ends_cleanly_after_a_failure_even_when_its_last_good_byte_ends_a_page(tmp_path):
    """Catches: the end records (Data End, Footer, magic) needing new disk space after the failure, so
    a take whose last good chunk ends on a page boundary of a full disk is left without its end."""
    import struct

    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    from devices.takefile import MAGIC, TakeFile, take_end

    with small_disk(tmp_path / "disk") as disk:
        path = str(disk / "take.mcap")
        f = TakeFile(path)
        pad = 4096 - len(MAGIC) - 9
        f.sink.write(MAGIC + struct.pack("<BQ", 0x80, pad) + bytes(pad))  # a private record: readers skip it
        f.commit()
        assert f.good == 4096
        filler = fill(disk)
        f.sink.write(bytes(20000))
        with pytest.raises(OSError):
            f.commit()
        note = {"error": "No space left on device"}
        assert f.end_at_last_good(note)
        f.close()
        data = open(path, "rb").read()
        assert data[4096:] == take_end(note)
        with open(path, "rb") as fh:
            assert isinstance(list(StreamReader(fh).records)[-1], Footer)
        os.unlink(filler)
