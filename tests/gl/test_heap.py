"""The padded heap (`runtime.heap`): a show's frames reuse the driver's memory instead of faulting it in.

Each case is a fresh process: the allocator's settings belong to the process, and a test
process has already made and freed whatever other tests did."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.gl

ROOT = Path(__file__).resolve().parents[2]

# 82k triangles drawn 30 times at 640x360, as a show draws them: render, read back, again
FRAMES = r"""
import json, resource, sys
from runtime.blend import Blender
from runtime.heap import heap_pad
from runtime.motion import Library
from runtime.render import HeadlessContext, Renderer
from tests.helpers import sphere
mesh = sphere(6)
hc = HeadlessContext((640, 360))
blender = Blender(mesh, Library(mesh.n_vertices), backend="cpu", ctx=hc.ctx)
r = Renderer(hc.ctx, mesh, blender.vertex_buffer, size=(640, 360), top_first=True, samples=0, supersample=1)
reader = r.reader()
def frame(i):
    reader.submit(r.render(), i)
    reader.flush()
for i in range(5):
    frame(i)
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for i in range(30):
    frame(i)
f1 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
print(json.dumps({"pad": heap_pad(), "faults_per_frame": (f1 - f0) / 30}))
"""

# glibc's initial trim and mmap thresholds (128 KiB), pinned: glibc raises its own as a process frees
# large blocks, and a test process's history is not this test's to choose
GLIBC_DEFAULTS = "glibc.malloc.trim_threshold=131072:glibc.malloc.mmap_threshold=131072"

PAD = r"""
import json
from runtime.heap import heap_pad, keep_freed_memory
first = keep_freed_memory()
print(json.dumps({"first": first, "again": keep_freed_memory(1), "pad": heap_pad()}))
"""


def _run(code: str, **env) -> dict:
    full = {k: v for k, v in os.environ.items() if k not in ("MIMESYS_HEAP_PAD", "GLIBC_TUNABLES")}
    full.update(env)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=full, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _glibc() -> bool:
    import ctypes

    try:
        ctypes.CDLL("libc.so.6").gnu_get_libc_version
    except (OSError, AttributeError):
        return False
    return True


@pytest.mark.skipif(not sys.platform.startswith("linux") or not _glibc(), reason="glibc's allocator only")
def test_a_shows_frames_fault_no_memory_in_once_the_heap_is_padded():
    """Catches the pad not set where a context is made, or too small for a frame's scene. A frame
    of 82k triangles frees megabytes of the driver's binned scene; unpadded, glibc gives them back
    and the next frame faults them in again. Both processes start from glibc's own thresholds
    (GLIBC_DEFAULTS: unpinned, glibc raises them as the process frees large blocks, so what an
    unpadded process faults depends on what it did before: 200–1,500 faults a frame were seen).
    The control, unpadded: about 2,300 faults a frame on the development machine (llvmpipe);
    over 256 asserted, twice the padded bound. Padded: none, or (in some processes, by where the
    heap's chunks happen to lie) 79 a frame that no system call explains. Under 128 a frame."""
    padded = _run(FRAMES, GLIBC_TUNABLES=GLIBC_DEFAULTS)
    bare = _run(FRAMES, MIMESYS_HEAP_PAD="0", GLIBC_TUNABLES=GLIBC_DEFAULTS)
    assert padded["pad"] == 64 << 20 and bare["pad"] == 0
    assert padded["faults_per_frame"] < 128, padded
    # the control: this loop does fault without the pad (else this test would prove nothing here)
    assert bare["faults_per_frame"] > 256, (bare, padded)


@pytest.mark.skipif(not sys.platform.startswith("linux") or not _glibc(), reason="glibc's allocator only")
@pytest.mark.parametrize("env, pad", [({}, 64 << 20), ({"MIMESYS_HEAP_PAD": "8"}, 8 << 20),
                                      ({"MIMESYS_HEAP_PAD": "0"}, 0), ({"MIMESYS_HEAP_PAD": "lots"}, 64 << 20),
                                      ({"GLIBC_TUNABLES": "glibc.malloc.top_pad=1048576"}, 0)],
                         ids=["default", "8MiB", "off", "garbage-is-default", "tunables-rule"])
def test_the_pad_is_set_once_as_the_environment_says(env, pad):
    got = _run(PAD, **env)
    assert got == {"first": pad, "again": pad, "pad": pad}
