"""decompose's two optional stages on a benchmark's command line: ``--[no-]hierarchy`` and ``--[no-]creases``.

A flag not given leaves decompose's default (both on).
"""

from __future__ import annotations

import argparse

NAMES = ("hierarchy", "creases")
HELP = {"hierarchy": "with or without the hierarchical refinement (Sec. 6.3; default: decompose's, with)",
        "creases": "with or without the boundaries moved onto creases (default: decompose's, with)"}


def add_flags(ap: argparse.ArgumentParser, names=NAMES) -> None:
    """``--NAME`` / ``--no-NAME`` for each of `names`, default None (not given)."""
    for name in names:
        ap.add_argument(f"--{name}", action=argparse.BooleanOptionalAction, default=None, help=HELP[name])


def given(args: argparse.Namespace, names=NAMES) -> dict:
    """The flags given, as decompose keyword arguments."""
    return {k: getattr(args, k) for k in names if getattr(args, k) is not None}
