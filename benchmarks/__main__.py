"""Run the benchmark figures and print them (one JSON object with --json)."""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import statistics
import sys

import benchmarks
from benchmarks import FIGURES

# Every module of the package registers its figures when it is imported.
for _info in pkgutil.iter_modules(benchmarks.__path__):
    if not _info.name.startswith("_"):
        importlib.import_module(f"benchmarks.{_info.name}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="NAME",
        help="run only this figure (repeatable)",
    )
    parser.add_argument(
        "--repeat", type=int, default=None, help="override each figure's repeat count"
    )
    parser.add_argument("--list", action="store_true", help="list the figures and exit")
    args = parser.parse_args(argv)
    if args.list:
        for f in FIGURES.values():
            print(f"{f.name:28s} {f.unit:10s} {f.doc}")
        return 0
    unknown = [n for n in args.only if n not in FIGURES]
    if unknown:
        print(
            f"error: unknown figure {unknown[0]!r}; choose from: {', '.join(FIGURES)}",
            file=sys.stderr,
        )
        return 2
    out = {}
    for f in FIGURES.values():
        if args.only and f.name not in args.only:
            continue
        values = [f.fn() for _ in range(args.repeat or f.repeat)]
        out[f.name] = {"value": round(statistics.median(values), 6), "unit": f.unit}
        if not args.json:
            print(f"{f.name:28s} {out[f.name]['value']:>12.4f} {f.unit}", file=sys.stderr)
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
