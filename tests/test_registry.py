import sys

import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.extract import EXTRACTOR_OPTIONS, EXTRACTORS
from coralmeter.generate import GENERATORS
from coralmeter.models import BACKBONES
from coralmeter.registry import Registry
from coralmeter.render import LAYOUTS
from coralmeter.train.config import PRESETS


def test_entries_by_name_and_unknown_names_list_the_choices():
    registry = Registry("colour", {"red": 1, "blue": 2})
    assert registry["blue"] == 2 and registry.names() == ("red", "blue") and "red" in registry and len(registry) == 2
    with pytest.raises(CoralmeterError, match="unknown colour 'green': choose one of red, blue"):
        registry["green"]


def test_string_entries_are_imported_on_first_use():
    registry = Registry("function", {"dumps": "json:dumps"})
    import json

    assert registry["dumps"] is json.dumps
    assert dict(registry.items()) == {"dumps": json.dumps}


def test_pyg_loads_only_with_a_pyg_backbone():
    import subprocess

    code = ("import sys; from coralmeter.models import BACKBONES; from coralmeter.models.regressor import build_regressor;"
            "from coralmeter.models.settings import ModelSettings; build_regressor(ModelSettings(k=4, channels=(8,)));"
            "assert 'torch_geometric' not in sys.modules; BACKBONES['gcn']; assert 'torch_geometric' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_every_backend_family_uses_the_registry():
    for registry in (GENERATORS, EXTRACTORS, EXTRACTOR_OPTIONS, BACKBONES, PRESETS, LAYOUTS):
        assert isinstance(registry, Registry) and len(registry) >= 1
    assert EXTRACTORS.names() == EXTRACTOR_OPTIONS.names()
    assert LAYOUTS["section80"].default_views == 16
