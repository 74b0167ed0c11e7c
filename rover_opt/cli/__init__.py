"""The command line: ``main(argv) -> int`` over the library."""

from rover_opt.cli.commands import build_parser, main

__all__ = ["build_parser", "main"]
