"""The `hrc-cell` command line: the parser made from each group's
`add_parsers`, with the options every command takes (-v, -q), defaults in
every help, a "did you mean" for a mistyped command or choice, and the
errors turned into exit codes (2: bad input, named; 1: a failure, with
-v for its traceback)."""

import argparse
from importlib.metadata import version
import logging
from pathlib import Path
import re
import sys

from cell import __version__
from cell.cli import experiments, figures, realtime, simulation
from cell.core.errors import CellInputError, did_you_mean

GROUPS = (simulation, experiments, figures, realtime)


class HelpFormatter(argparse.HelpFormatter):
    """Adds "(default: X)" to an option's help unless the help says its
    default already or the option has none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (
                None, False, argparse.SUPPRESS) or not action.option_strings:
            return text
        return f"{text} (default: {action.default})"


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose "invalid choice" error suggests the
    nearest choice (`simulat` -> `simulate`)."""

    def error(self, message):
        match = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)",
                          message)
        if match:
            choices = re.findall(r"'([^']*)'", match.group(2))
            message += did_you_mean(match.group(1), choices)
        super().error(message)


def _common_options(parser):
    """-v and -q, accepted after the command as well as before it."""
    names = {s for a in parser._actions for s in a.option_strings}
    parser.add_argument("-v", "--verbose", action="store_true",
                        default=argparse.SUPPRESS,
                        help="log Drake's and the cell's messages, and "
                             "show a failure's traceback")
    if "-q" not in names:
        parser.add_argument("-q", "--quiet", action="store_true",
                            help="no progress output")


def make_parser():
    """The whole command line."""
    parser = Parser(
        prog="hrc-cell", formatter_class=HelpFormatter,
        description="Simulate the safe, responsive human-robot "
                    "collaborative assembly cell of Scimmi et al. 2021.")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log Drake's and the cell's messages, and "
                             "show a failure's traceback")
    parser.add_argument(
        "--version", action="version",
        version=f"hrc-cell {__version__} (drake {version('drake')})",
        help="print the version of hrc-cell and of Drake, and exit")
    commands = parser.add_subparsers(dest="command", required=True,
                                     metavar="COMMAND", parser_class=Parser)
    for group in GROUPS:
        group.add_parsers(commands)
    for sub in commands.choices.values():
        sub.formatter_class = HelpFormatter
        _common_options(sub)
    return parser


# The options that name a file a command writes.
OUTPUT_FILES = ("json", "records", "log", "html")


def check_outputs(args):
    """Every output file's folder exists, before any work is done (a run
    of minutes must not end in an unwritable path)."""
    for name in OUTPUT_FILES:
        path = getattr(args, name, None)
        if not isinstance(path, str) or path == "auto":
            continue
        folder = Path(path).resolve().parent
        if not folder.is_dir():
            raise CellInputError(path, f"--{name}: the folder {folder} does "
                                 "not exist")
        if Path(path).is_dir():
            raise CellInputError(path, f"--{name}: is a folder, not a file")


def main(argv=None):
    args = make_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else
                        logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        check_outputs(args)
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
