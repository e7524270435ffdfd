"""The documentation and the comments say what the code is: no design step named by number, every
section of docs/spec.md they cite exists, and every source file they name is there."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "docs" / "spec.md"


def _tracked_text() -> dict[str, str]:
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    out = {}
    for name in files:
        if name.endswith((".py", ".md", ".toml", ".c", ".h", ".json", ".parm")) or name == "Makefile":
            path = ROOT / name
            if path.is_file():
                out[name] = path.read_text(errors="replace")
    return out


def test_no_design_step_is_named_by_its_number():
    tags = {name: sorted(set(re.findall(r"\bV-\d+b?\b", text))) for name, text in _tracked_text().items()}
    assert {name: t for name, t in tags.items() if t} == {}


def test_every_cited_section_of_the_spec_exists():
    sections = {int(n) for n in re.findall(r"^## (\d+)\.", SPEC.read_text(), flags=re.M)}
    assert sections == set(range(1, 9))
    cited = {}
    for name, text in _tracked_text().items():
        for first, last in re.findall(r"spec\.md[`'\"]? ?§(\d+)(?:-(\d+))?", text):
            cited.setdefault(name, set()).update(range(int(first), int(last or first) + 1))
    assert cited, "nothing cites docs/spec.md"
    assert {name: sorted(c - sections) for name, c in cited.items() if c - sections} == {}


def test_every_source_file_the_docs_name_is_there():
    named = set()
    for name, text in _tracked_text().items():
        if name.endswith(".md"):
            named |= set(re.findall(r"\b((?:hil|controller_runtime|fmu_plant|bench|tests)/[\w/]+\.(?:py|c|h))\b", text))
    assert len(named) > 20, named
    missing = sorted(p for p in named if not (ROOT / p).is_file())
    assert missing == []
