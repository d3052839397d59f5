"""The command line: parses arguments, calls the pipeline, prints. No numerics here."""

from .main import build_parser, main

__all__ = ["build_parser", "main"]
