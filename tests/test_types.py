"""The type checker runs on the installed tree (tools/check_types.py) and fails on a
planted type error, reported at the checkout's path (issue 14, item 3).

The clean run is the README's test command itself (`.ci/run` runs the script before
pytest); this test shows that a violation would stop it.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _check_types():
    sys.path.insert(0, str(ROOT / "tools"))
    spec = importlib.util.spec_from_file_location("check_types", ROOT / "tools/check_types.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.timeout(600)
def test_a_planted_type_error_in_the_control_layer_fails_the_check(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _check_types().main(["--plant", "gelloforce.control.loop"]) == 1
    out = capsys.readouterr().out
    assert "control/loop.py" in out and "[assignment]" in out and "Found 1 error" in out
    assert "gelloforce-types-" not in out  # the checkout's path, not the temporary copy's
