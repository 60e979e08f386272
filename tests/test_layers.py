"""The layer contract holds on the installed tree, and a planted violation breaks it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _check_layers():
    spec = importlib.util.spec_from_file_location("check_layers", ROOT / "tools/check_layers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["check_layers"] = module
    spec.loader.exec_module(module)
    return module


def test_one_top_level_package_and_the_layers_hold(capsys: pytest.CaptureFixture[str]) -> None:
    assert _check_layers().main([]) == 0
    assert "1 kept, 0 broken" in capsys.readouterr().out


def test_a_lower_layer_importing_a_higher_one_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _check_layers().main(["--plant", "gelloforce.control.loop:gelloforce.app"]) == 1
    out = capsys.readouterr().out
    assert "BROKEN" in out and "gelloforce.control is not allowed to import gelloforce.app" in out
