"""One default method everywhere: the wire models, the SDK, the CLI and the pipeline name the same
registered method, and the shipped install registers it."""

from __future__ import annotations

import argparse
import inspect

from forcegrasp import api
from forcegrasp.client import AsyncClient, Client
from forcegrasp.commands import generate as generate_command
from forcegrasp.model import pipeline
from forcegrasp.model.methods import registry


def test_every_front_defaults_to_the_registered_default_method():
    assert api.DEFAULT_METHOD == registry.DEFAULT_METHOD == "force-aware"
    assert api.GenerateParams().method == registry.DEFAULT_METHOD
    for fn in (Client.generate, AsyncClient.generate, pipeline.generate):
        assert inspect.signature(fn).parameters["method"].default == registry.DEFAULT_METHOD
    parser = argparse.ArgumentParser()
    generate_command.add_arguments(parser)
    assert parser.parse_args(["mesh.stl", "--out", "o"]).method == registry.DEFAULT_METHOD


def test_the_default_method_is_registered_on_a_plain_install():
    assert registry.DEFAULT_METHOD in registry.method_names()
