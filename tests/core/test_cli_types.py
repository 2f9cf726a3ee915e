"""The CLI toolkit: every subcommand's help shows each real default once (no
"default: None", no "default: False", no literal %%), and the value types refuse
bad numbers with a usage error (exit status 2)."""

from __future__ import annotations

import argparse
import re

import pytest

from celhair.cli import build_parser
from celhair.cli_types import finite_float, non_negative_int, positive_float, positive_int
from tests.conftest import run_cli

COMMANDS = (
    "example",
    "validate",
    "info",
    "env",
    "import",
    "track",
    "cook",
    "sim",
    "render",
    "diff",
    "farm",
    "edit",
)


def test_the_parser_registers_exactly_these_subcommands():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(sub.choices) == set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_shows_each_real_default_once(command):
    result = run_cli(command, "--help")
    assert result.code == 0
    text = re.sub(r"\s+", " ", result.out)  # argparse wraps help text
    assert "default: None" not in text and "default: False" not in text and "%%" not in text
    for entry in re.split(r" (?=--?[a-z])", text):
        assert entry.count("(default") <= 1, entry
    assert "example" in result.out


def test_spp_default_is_shown_and_real():
    text = re.sub(r"\s+", " ", run_cli("render", "--help").out)
    assert "(antialiasing) (default: 1)" in text


@pytest.mark.parametrize(
    "kind, good, bad",
    [
        (positive_float, [("0.5", 0.5), ("3", 3.0)], ["0", "-1", "nan", "inf", "x"]),
        (positive_int, [("4", 4)], ["0", "-2", "1.5", "x"]),
        (non_negative_int, [("0", 0), ("7", 7)], ["-1", "x"]),
        (finite_float, [("-2.5", -2.5)], ["nan", "-inf", ""]),
    ],
)
def test_number_types(kind, good, bad):
    for text, value in good:
        assert kind(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError):
            kind(text)


def test_a_bad_flag_value_is_a_usage_error():
    result = run_cli("render", "shot.usda", "--spp", "0")
    assert result.code == 2 and "--spp" in result.err and "greater than zero" in result.err
