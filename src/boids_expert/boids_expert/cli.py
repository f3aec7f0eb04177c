"""Command-line plumbing shared by the package's tools: every bad input is one error line."""

import argparse


def one_line(exc) -> str:
    """Return an exception as one line (the file name of an OSError included)."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        return f'{exc.strerror}: {exc.filename}'
    return ' '.join(str(exc).split())


class UsageError(Exception):
    """A bad command line."""


class Parser(argparse.ArgumentParser):
    """Argument parser that reports a bad argument as one ``error: ...`` line."""

    def error(self, message):
        """Raise UsageError instead of printing usage and exiting."""
        raise UsageError(f'{message} (see --help)')
