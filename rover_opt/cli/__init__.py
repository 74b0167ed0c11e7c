"""The command line, a thin layer over the library: :mod:`.flags` (exit codes, flag limits and
types), :mod:`.commands` (one function per command), :mod:`.parser` (the argparse tree) and
:mod:`.main` (``main(argv) -> int``: outcomes to exit codes)."""

from rover_opt.cli.flags import EXIT_CODES
from rover_opt.cli.main import main
from rover_opt.cli.parser import build_parser

__all__ = ["EXIT_CODES", "build_parser", "main"]
