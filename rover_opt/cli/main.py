"""``main(argv) -> int``: parse, run the command, and turn every outcome into an exit code
(:data:`~rover_opt.cli.flags.EXIT_CODES`) with one line on stderr."""

from __future__ import annotations

import logging
import os
import re
import sys
import traceback

from tqdm import tqdm

from rover_opt.cli.flags import PROG
from rover_opt.cli.parser import build_parser
from rover_opt.core.errors import (
    ArgumentError,
    RoverOptError,
    SolverError,
    SweepIncomplete,
)
from rover_opt.core.util import clear_interrupt, interrupted, sigint_flag


class _TqdmHandler(logging.Handler):
    """Log lines on stderr that do not break a progress bar."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(f"{PROG}: {self.format(record)}", file=sys.stderr)
        except Exception:  # logging must never take a run down
            self.handleError(record)


def _setup_logging(quiet: bool) -> None:
    log = logging.getLogger("rover_opt")
    for h in list(log.handlers):
        if isinstance(h, _TqdmHandler):
            log.removeHandler(h)
    log.addHandler(_TqdmHandler())
    log.setLevel(logging.WARNING if quiet else logging.INFO)
    log.propagate = False


#: Flags whose value is a comma-separated list of numbers that may start with a minus.
NUMBER_LISTS = ("--slip",)
_NUMBER_LIST = re.compile(r"^-[\d.]")


def _negative_lists(argv: list[str]) -> list[str]:
    """``--slip -0.3,0.2`` as ``--slip=-0.3,0.2``: argparse takes a value that starts with a
    minus and is not one plain number for an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in NUMBER_LISTS and i + 1 < len(argv) and _NUMBER_LIST.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (see :data:`EXIT_CODES`)."""
    clear_interrupt()
    parser = build_parser()
    argv = _negative_lists(sys.argv[1:] if argv is None else list(argv))
    debug = "--debug" in argv
    try:
        with sigint_flag():
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return 0
            _setup_logging(getattr(args, "quiet", False))
            return int(args.func(args))
    except SystemExit as e:  # --help, --version
        return int(e.code or 0)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except SweepIncomplete as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    except SolverError as e:
        if interrupted():
            print(f"{PROG}: interrupted", file=sys.stderr)
            return 130
        print(f"{PROG}: solver failure: {e}", file=sys.stderr)
        return 3
    except ArgumentError as e:  # the library names its parameter: report the flag
        print(f"{PROG}: error: {e.flag}: {e.message}", file=sys.stderr)
        return 2
    except RoverOptError as e:  # ConfigError, AssemblyError, RunFolderExists, UsageError…
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the flush at exit
        return 0
    except OSError as e:  # an --out or --csv that cannot be written, a full disk
        where = f"{e.filename}: " if e.filename else ""
        print(f"{PROG}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except Exception as e:
        if interrupted():
            print(f"{PROG}: interrupted", file=sys.stderr)
            return 130
        if debug:
            traceback.print_exc()
        first = str(e).splitlines()[0] if str(e) else ""
        print(f"{PROG}: internal error: {type(e).__name__}: {first[:300]} (a bug; rerun with "
              "--debug for the traceback and please report it)", file=sys.stderr)
        return 4


if __name__ == "__main__":
    sys.exit(main())
