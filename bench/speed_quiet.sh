#!/usr/bin/env bash
# Issue 21's measurements in one go, on a quiet machine (nothing else running: the drop counts are
# wall-clock figures). From the repository root, after ./dev setup:
#   OUT=/tmp/qb BEFORE=/tmp/old-tree bash bench/speed_quiet.sh
# BEFORE (optional): another tree to set the Frog's frame beside (git archive REV | tar -x -C DIR).
# Writes one JSON (or text) file per measurement into $OUT, and the load average before and after.
set -u
OUT=${OUT:-/tmp/mimesys-speed}
mkdir -p "$OUT"
M=.venv/bin/mimesys
uptime > "$OUT/uptime_start.txt"
$M bench latency --json --seconds 30 --fps 60 --size 640x360 --no-ndi > "$OUT/lat60_auto.json" 2> "$OUT/lat60_auto.err"
$M bench latency --json --seconds 30 --fps 60 --size 640x360 --no-ndi --lod 0 > "$OUT/lat60_lod0.json" 2> "$OUT/lat60_lod0.err"
$M bench latency --json --seconds 30 --fps 30 --size 1280x720 --no-ndi > "$OUT/lat30_auto.json" 2> "$OUT/lat30_auto.err"
$M bench latency --json --seconds 30 --fps 30 --size 1280x720 --no-ndi --lod 0 > "$OUT/lat30_lod0.json" 2> "$OUT/lat30_lod0.err"
$M bench blend --quick --json > "$OUT/blend.json" 2> "$OUT/blend.err"
$M bench studio --json > "$OUT/studio.json" 2> "$OUT/studio.err"
$M bench flood --json > "$OUT/flood.json" 2> "$OUT/flood.err"
.venv/bin/python bench/heap_pad.py --json > "$OUT/heap_pad.json" 2> "$OUT/heap_pad.err"
if [ -n "${BEFORE:-}" ]; then
  .venv/bin/python bench/render_before_after.py --before "$BEFORE" \
    --configs 1280:720:live,1280:720:off,640:360:off,1280:720:ss2,640:360:ss2 --rounds 8 \
    > "$OUT/before_after.txt" 2> "$OUT/before_after.err"
fi
uptime > "$OUT/uptime_end.txt"
