"""Command line: ``srwbc-viz serve | run | bench``."""

from __future__ import annotations

import argparse
import json
import sys

from srwbc_viz.errors import SrwbcError

__all__ = ["main"]


def _bench(args: argparse.Namespace) -> int:
    from srwbc_viz import bench

    result = bench.bench_controller(steps=args.steps)
    print(json.dumps(result, indent=None if args.json else 2) if args.json else bench.format_table(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="srwbc-viz", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="controller timings (median and p99)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--steps", type=int, default=3000, help="controller steps to time (default 3000)")
    b.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SrwbcError as exc:
        print(f"srwbc-viz: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
