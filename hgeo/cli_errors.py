"""The one-line error conventions every `hgeo` command line shares.

`OneLineParser` makes argparse's usage errors one line; `fail` prints `PROG: message` as one line on
stderr and returns the exit status 2; `positive_int` is the argparse type of counts.
"""

from __future__ import annotations

import argparse
import sys


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are one line (`hgeo train: --steps: invalid int value: 'x'`), exit 2."""

    def error(self, message):
        self.exit(2, f'{self.prog}: {message} (see {self.prog} --help)\n')


def fail(prog: str, message) -> int:
    """Print `PROG: message` (whitespace folded to one line) on stderr; return the exit status 2."""
    text = ' '.join(str(message).split()) or type(message).__name__
    print(f'{prog}: {text}', file=sys.stderr)
    return 2


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1, else a one-line `ArgumentTypeError`."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {value}')
    return value


__all__ = ['OneLineParser', 'fail', 'positive_int']
