"""Running the studio as a user does, under the test display: a real `mimesys evolve` process playing a
script of input events (evolution/studio/script.py), its log lines and its layout.json files read back."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CLI = "import sys; from runtime.cli import main; sys.exit(main(sys.argv[1:]))"


def run_studio(rig, session, events: list[dict], shots: Path, display: str, *args, timeout: float = 300) -> dict:
    """Play `events` in the studio on `rig` with `session`; {"log": [json lines], "out", "err", "shots"}.
    Fails with the studio's stderr when it does not exit 0."""
    shots = Path(shots)
    shots.mkdir(parents=True, exist_ok=True)
    script = shots / "events.jsonl"
    script.write_text("".join(json.dumps(e) + "\n" for e in events), encoding="utf-8")
    env = dict(os.environ, DISPLAY=display)
    proc = subprocess.run([sys.executable, "-c", CLI, "evolve", str(rig), "--session", str(session), "--script",
                           str(script), "--screenshot-dir", str(shots), *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-4000:]
    log = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    return {"log": log, "out": proc.stdout, "err": proc.stderr, "shots": shots}


def layout(shots: Path, name: str) -> dict:
    """The layout written with screenshot `name` (``NAME.png`` → ``NAME.layout.json``)."""
    return json.loads((Path(shots) / (Path(name).stem + ".layout.json")).read_text())


def done(log: list[dict]) -> list[str]:
    return [e["done"] for e in log if "done" in e]


def refused(log: list[dict]) -> list[dict]:
    return [e for e in log if "refused" in e]
