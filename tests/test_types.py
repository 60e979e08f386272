"""The type checker runs from the checkout (tools/check_types.py) and fails on a planted
type error in every package, reported at the checkout's path (issues 14 and 29).

The clean run is the README's test command itself (`.ci/run` runs the script before
pytest, which also leaves the incremental cache this test starts from); this test shows
that a violation anywhere would stop it.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _check_types():
    spec = importlib.util.spec_from_file_location("check_types", ROOT / "tools/check_types.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("check_types", module)
    spec.loader.exec_module(module)
    return module


@pytest.mark.timeout(900)
def test_a_planted_type_error_in_every_package_fails_the_check(
    capsys: pytest.CaptureFixture[str],
) -> None:
    check = _check_types()
    before = {
        p: (ROOT / check.module_path(m)).read_bytes()
        for p, m in zip(check.PACKAGES, check.PLANT_EACH, strict=True)
    }
    assert check.main(["--plant-each"]) == 1
    out = capsys.readouterr().out
    found = re.findall(r"(?m)^(\w+)/\S+\.py:\d+: error: .*\[assignment\]$", out)
    assert sorted(found) == sorted(check.PACKAGES), out
    assert f"Found {len(check.PACKAGES)} errors" in out
    assert "gelloforce-types-" not in out  # the checkout's path, not the planted copy's
    assert re.search(r"Any: \d+ lines in [\d.]+ kLOC of code", out)
    # Nothing in the checkout was touched.
    for package, module in zip(check.PACKAGES, check.PLANT_EACH, strict=True):
        assert (ROOT / check.module_path(module)).read_bytes() == before[package]


def test_every_package_is_checked_strictly_and_only_third_party_imports_may_be_missing():
    import tomllib

    mypy = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert "ignore_missing_imports" not in mypy  # never globally: a typo of ours must fail
    for override in mypy["overrides"]:
        modules = override["module"]
        if override.get("ignore_missing_imports"):
            assert not any(m.startswith("gelloforce") for m in modules), modules
        if override.get("disallow_untyped_defs"):
            assert modules == ["gelloforce.*"]
