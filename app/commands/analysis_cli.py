"""`gaitid analyze` and `gaitid demo`: the core pipeline from the command line."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the analysis subcommands to the `gaitid` parser."""
