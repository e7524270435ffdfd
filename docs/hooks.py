"""MkDocs hooks: the README is the site's home page and CHANGELOG.md its changelog, each taken
from the repository's root as it is (their links to docs/ pages rewritten for the site), so the
site holds no second copy of either."""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
FROM_ROOT = {"index.md": "README.md", "changelog.md": "CHANGELOG.md"}


def site_text(name: str) -> str:
    """A root file's text with its links made relative to docs/."""
    text = (ROOT / name).read_text()
    text = re.sub(r"\]\(docs/", "](", text)
    return text.replace("](CHANGELOG.md)", "](changelog.md)").replace("](README.md)", "](index.md)")


def on_files(files: Files, config) -> Files:
    for uri, name in FROM_ROOT.items():
        files.append(File.generated(config, uri, content=site_text(name)))
    return files
