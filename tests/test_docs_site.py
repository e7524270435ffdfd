"""The documentation: the site builds with `mkdocs build --strict` (no broken link or anchor, no
page missing from it), the generated reference pages equal what the schema, the enum and the
parser give, the README stays a guide of at most 250 lines, and neither it nor the site speaks of
how the project was developed."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from controller_runtime.scenario import reference
from controller_runtime.scenario.schema import ScenarioConfig

DOCS = ROOT / "docs"
GENERATE = DOCS / "generate_reference.py"


def _pages() -> dict[str, str]:
    pages = {str(p.relative_to(ROOT)): p.read_text() for p in sorted(DOCS.rglob("*.md"))}
    for name in ("README.md", "CHANGELOG.md"):
        pages[name] = (ROOT / name).read_text()
    return pages


def test_the_generated_reference_pages_are_what_the_code_gives():
    result = subprocess.run([sys.executable, str(GENERATE), "--check"], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_scenario_reference_holds_every_table_and_key_of_the_schema():
    import msgspec.inspect as mi

    page = reference.markdown()
    documented = set(reference.tables())

    def walk(path: str, info: mi.StructType) -> None:
        for f in info.fields:
            assert f"| `{f.name}` |" in page, f"{path}.{f.name}"
            subs = reference._struct_types(f.type)
            if subs and all(s.fields for s in subs):
                name = f"{path}.{f.name}".strip(".")
                assert name in documented, name
                for s in subs:
                    walk(name, s)

    walk("", mi.type_info(ScenarioConfig))
    assert {"vehicle", "controller", "controller.guidance", "reference", "fmu.variables",
            "calibration.steering"} <= documented


def test_a_changed_default_changes_the_scenario_page(monkeypatch):
    """The page follows the schema: nothing in it is typed by hand."""
    import msgspec
    import msgspec.inspect as mi

    real = mi.type_info

    def changed(t):  # the schema, as if its duration's default were 12.5 s
        info = real(t)
        if t is not ScenarioConfig:
            return info
        fields = tuple(msgspec.structs.replace(f, default=12.5) if f.name == "duration" else f for f in info.fields)
        return msgspec.structs.replace(info, fields=fields)

    before = reference.markdown()
    monkeypatch.setattr(mi, "type_info", changed)
    after = reference.markdown()
    assert "| `duration` | number | > 0, <= 1e+06 | `10` |" in before
    assert "| `duration` | number | > 0, <= 1e+06 | `12.5` |" in after


@pytest.mark.skipif(shutil.which("mkdocs", path=str(Path(sys.executable).parent)) is None,
                    reason="mkdocs is not installed (make test installs it)")
def test_the_site_builds_strictly(tmp_path):
    mkdocs = Path(sys.executable).parent / "mkdocs"
    result = subprocess.run([str(mkdocs), "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
                            capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
                            timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    for page in ("index.html", "reference/scenario/index.html", "reference/exit-status/index.html",
                 "guide/sitl-ardupilot/index.html", "changelog/index.html"):
        assert (tmp_path / "site" / page).is_file(), page
    home = (tmp_path / "site" / "index.html").read_text()
    assert "make run" in home and "guide/sim/" in home  # the README is the home page, its links the site's


def test_every_page_is_in_the_sites_navigation():
    nav = (ROOT / "mkdocs.yml").read_text()
    listed = set(re.findall(r":\s*([\w/.-]+\.md)\s*$", nav, flags=re.M))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert pages - listed == set(), "pages the site's navigation leaves out"
    assert listed - pages - {"index.md", "changelog.md"} == set(), "navigation entries with no page"


def test_the_readme_is_a_guide_of_at_most_250_lines():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    assert "make run" in text and "make test" in text
    for link in re.findall(r"\]\(([^)#]+)", text):
        if not link.startswith("http"):
            assert (ROOT / link).exists(), link


# How the project was developed, which a user's documentation does not tell: a first person, an
# internal issue number, what was tried at an earlier time
HISTORY = [
    (r"(?<![\w/])I(?![\w/])(?!\s*[\d.])", "the first person"),  # not P/I, I/O, "I 0.5" (a gain)
    (r"\b[Ii]ssue #?\d+|#\d{2,}\b", "an issue number"),
    (r"\bas the issue (?:asked|says)\b", "the issue"),
    (r"\bat (?:the|an) (?:last|earlier|previous)\b", "an earlier time"),
    (r"\bbefore (?:this|that|the) change\b|\bno longer\b|\bused to\b", "a change"),
    (r"\b(?:this|that|the same|an earlier|the last|one) session\b", "a development session"),
]


@pytest.mark.parametrize("pattern, what", HISTORY, ids=[w for _, w in HISTORY])
def test_no_page_speaks_of_how_the_project_was_developed(pattern, what):
    found = {}
    for name, text in _pages().items():
        if name == "CHANGELOG.md":  # the history lives there
            continue
        lines = [line.strip()[:100] for line in text.splitlines() if re.search(pattern, line)]
        if lines:
            found[name] = lines
    assert found == {}, f"{what} in: {found}"
