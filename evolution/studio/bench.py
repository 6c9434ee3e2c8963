"""``mimesys bench studio`` (placeholder while the studio is built)."""


def register_bench(bench_subparsers) -> None:
    pass
