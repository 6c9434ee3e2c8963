"""Benchmark: Basic Motions per second of the material function (prints JSON).

    python bench/material.py                 # synthetic 20k-vertex head
    python bench/material.py RIG --line NAME # a rig's line
"""

import sys

from evolution.cli import bench_main

if __name__ == "__main__":
    sys.exit(bench_main(sys.argv[1:]))
