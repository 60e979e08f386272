"""Every path a doc, docstring or comment names exists, and every dotted module it names.

Paths go stale quietly: a module renamed, a test moved, a doc that cites a file the repo
never had. This reads every tracked source and doc file for references into the
project's own folders (``control/loop.py``, ``tests/episode/``, ```episode.EpisodeWriter```)
and checks each against the checkout.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("app", "control", "episode", "learning", "sim", "studies", "frontend", "tests")
FOLDERS += ("benchmarks", "tools", "docs")
SUFFIXES = ("py", "md", "html", "js", "css", "toml", "json", "ini", "sh", "txt", "png", "xml")
#: A path into a folder, ending in a file name with a known suffix, or in "/".
_FOLDER = "|".join(FOLDERS)
_SUFFIX = "|".join(SUFFIXES)
PATH = re.compile(
    rf"(?<![\w./-])((?:{_FOLDER})/(?:[\w.-]+/)*(?:[\w-]+(?:\.[\w-]+)*\.(?:{_SUFFIX})\b|))"
)
#: A dotted module path in backticks, optionally under ``gelloforce.``.
DOTTED = re.compile(
    r"`(?:gelloforce\.)?((?:app|control|episode|learning|sim|studies)(?:\.[A-Za-z_]\w*)+)"
)
#: References that name what no longer exists on purpose, with why.
HISTORY = {
    "learning/episode/": "docs/architecture.md: where the episode format used to live",
}


def _tracked() -> list[Path]:
    out = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True
    ).stdout.split()
    keep = (".py", ".md", ".html", ".js")
    return [ROOT / f for f in out if f.endswith(keep) and not f.startswith("results/")]


def _module_exists(parts: list[str]) -> bool:
    for n in range(len(parts), 0, -1):
        base = ROOT.joinpath(*parts[:n])
        if base.with_suffix(".py").is_file() or (base / "__init__.py").is_file():
            return True
    return False


def test_every_named_path_exists() -> None:
    missing: dict[str, set[str]] = {}
    for path in _tracked():
        text = path.read_text(encoding="utf-8", errors="replace")
        where = str(path.relative_to(ROOT))
        for match in PATH.finditer(text):
            ref = match.group(1)
            if ref not in HISTORY and not (ROOT / ref).exists():
                missing.setdefault(ref, set()).add(where)
        for match in DOTTED.finditer(text):
            ref = match.group(1)
            if not _module_exists(ref.split(".")):
                missing.setdefault(ref, set()).add(where)
    report = "\n".join(f"  {ref} <- {', '.join(sorted(w))}" for ref, w in sorted(missing.items()))
    assert not missing, f"named but not in the checkout:\n{report}"
