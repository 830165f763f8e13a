"""The sweep's command line (app.cli.sweep_options): bad options are refused by name."""

import argparse
import importlib.util

import pytest

from app.cli.sweep_options import add_sweep_arguments, sweep_options
from app.config import ConfigError


def parse(*argv):
    parser = argparse.ArgumentParser()
    add_sweep_arguments(parser)
    return parser.parse_args(argv)


def test_ray_without_its_extra_names_the_extra(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(ConfigError, match=r"pip install -e '\.\[cluster\]'"):
        sweep_options(parse("--backend", "ray"))


@pytest.mark.parametrize("argv, word", [(("--jobs", "0"), "--jobs"),
                                        (("--address", "auto"), "--address")])
def test_impossible_options_are_refused_by_name(argv, word):
    with pytest.raises(ConfigError, match=word):
        sweep_options(parse(*argv))


def test_the_defaults():
    options = sweep_options(parse())
    assert (options.backend, options.jobs, options.resume) == ("processes", None, False)
