"""Run every benchmark of the project (``make bench``): each ``scripts/bench_*.py`` in turn.

Each benchmark prints its own figures beside a peer measured in the same run, and the ratio.
``python scripts/bench.py core filters`` runs only the benchmarks whose names contain those words;
``--page docs/results/speed.md`` also writes everything they print as a results page.
"""

import argparse
import contextlib
import io
import runpy
import sys
from pathlib import Path

from controllers.threads import pin_single_thread


class _Tee(io.TextIOBase):
    """Writes to the terminal and keeps a copy (the benchmarks print as they measure)."""

    def __init__(self, stream):
        self.stream, self.copy = stream, io.StringIO()

    def write(self, text):
        self.copy.write(text)
        return self.stream.write(text)

    def flush(self):
        self.stream.flush()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "only", nargs="*", help="run only benchmarks whose file name contains these"
    )
    parser.add_argument(
        "--page",
        type=Path,
        default=None,
        help="also write the output as a results page with its provenance",
    )
    args = parser.parse_args(argv)
    _limit = pin_single_thread()  # the limit lasts while the limiter is referenced
    here = Path(__file__).resolve().parent
    benches = sorted(here.glob("bench_*.py"))
    if args.only:
        benches = [b for b in benches if any(word in b.stem for word in args.only)]
    if not benches:
        sys.exit("no benchmark matched")
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        for bench in benches:
            print(f"\n=== {bench.stem} ===", flush=True)
            sys.argv = [str(bench)]
            runpy.run_path(str(bench), run_name="__main__")
    if args.page is not None:
        from agents.benchmark.pages import command_line, write_page

        write_page(
            args.page,
            "Speed, each figure beside a peer measured in the same run",
            f"```text\n{tee.copy.getvalue().strip()}\n```",
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
