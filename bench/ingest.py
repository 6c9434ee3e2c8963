"""Print the ingest benchmark as JSON (see devices/bench.py): python bench/ingest.py [--messages N]."""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from devices.bench import run  # noqa: E402

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--messages", type=int, default=20000)
    print(json.dumps(run(messages=ap.parse_args().messages), indent=2))
