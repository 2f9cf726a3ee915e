"""The CLI toolkit every subcommand shares: argparse value types and the help formatter.

``HelpFormatter`` keeps descriptions and example epilogs as written and appends
``(default: X)`` to a flag's help once, only where X is a real value: not for
defaults of None or ``argparse.SUPPRESS`` (the help then says what happens when
the flag is absent), not for on/off switches, and not where the help already
names its default. Types raise ``argparse.ArgumentTypeError``, so a bad value is
one usage line with exit status 2.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; each real default shown once."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or action.default in (None, argparse.SUPPRESS):
            return text
        if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return f"{text} (default: %(default)s)"
        return text


def _number(text: str, kind: type) -> float | int:
    try:
        value = kind(text)
    except ValueError:
        what = "a whole number" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def finite_float(text: str) -> float:
    """A finite number (no NaN or infinity)."""
    return float(_number(text, float))


def positive_float(text: str) -> float:
    """A finite number greater than zero."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be greater than zero")
    return value


def non_negative_float(text: str) -> float:
    """A finite number of zero or more."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must not be negative")
    return value


def positive_int(text: str) -> int:
    """A whole number greater than zero."""
    value = int(_number(text, int))
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be greater than zero")
    return value


def non_negative_int(text: str) -> int:
    """A whole number of zero or more (counts where 0 means "all" or "none")."""
    value = int(_number(text, int))
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must not be negative")
    return value


def existing_file(text: str) -> Path:
    """A path naming an existing file (not a folder)."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a folder, not a file")
    return path


def existing_folder(text: str) -> Path:
    """A path naming an existing folder."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no such folder")
    return path
