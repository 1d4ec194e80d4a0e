"""Argument types shared by the command lines in ``scripts/``."""

import argparse
from collections.abc import Callable

__all__ = ["positive"]


def positive(kind: type) -> Callable[[str], float | int]:
    """argparse ``type=``: a finite number of ``kind`` (int or float) > 0, else a usage error
    (exit status 2) that says what was expected."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if not (value > 0 and value < float("inf")):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value

    parse.__name__ = f"positive {kind.__name__}"
    return parse
