"""Run every benchmark of the project (``make bench``): each ``scripts/bench_*.py`` in turn.

Each benchmark prints its own figures beside a peer measured in the same run, and the ratio.
``python scripts/bench.py core filters`` runs only the benchmarks whose names contain those words.
"""

import argparse
import runpy
import sys
from pathlib import Path

from controllers.threads import pin_single_thread


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "only", nargs="*", help="run only benchmarks whose file name contains these"
    )
    args = parser.parse_args(argv)
    _limit = pin_single_thread()  # the limit lasts while the limiter is referenced
    here = Path(__file__).resolve().parent
    benches = sorted(here.glob("bench_*.py"))
    if args.only:
        benches = [b for b in benches if any(word in b.stem for word in args.only)]
    if not benches:
        sys.exit("no benchmark matched")
    for bench in benches:
        print(f"\n=== {bench.stem} ===", flush=True)
        sys.argv = [str(bench)]
        runpy.run_path(str(bench), run_name="__main__")


if __name__ == "__main__":
    main()
