"""The tool's version: every JSON document and generated banner carries it."""

__version__ = "0.1.0"
