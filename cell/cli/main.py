"""The `hrc-cell` command line: the parser made from each group's
`add_parsers`, and the errors turned into exit codes (2: bad input, named;
1: a failure, with -v for its traceback)."""

import argparse
import logging
import sys

from cell.cli import experiments, figures, realtime, simulation
from cell.core.errors import CellInputError

GROUPS = (simulation, experiments, figures, realtime)


def make_parser():
    """The whole command line."""
    parser = argparse.ArgumentParser(
        prog="hrc-cell",
        description="Simulate the safe, responsive human-robot "
                    "collaborative assembly cell of Scimmi et al. 2021.")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log Drake's and the cell's messages")
    commands = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.add_parsers(commands)
    return parser


def main(argv=None):
    args = make_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else
                        logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        return args.run(args)
    except CellInputError as e:
        print(f"hrc-cell: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # a stuck run, an unreadable path, ...
        if args.verbose:
            raise
        print(f"hrc-cell: error: {type(e).__name__}: {e} (run with -v for "
              "the traceback)", file=sys.stderr)
        return 1
