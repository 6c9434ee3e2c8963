"""Benchmark: Basic Motions per second of the material function (prints JSON).

    python bench/material.py                 # synthetic 20k-vertex head
    python bench/material.py RIG --line NAME # a rig's line
"""

import os
import sys

try:
    from evolution.cli import bench_main
except ImportError:  # run from a checkout that is not installed
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from evolution.cli import bench_main

if __name__ == "__main__":
    sys.exit(bench_main(sys.argv[1:]))
