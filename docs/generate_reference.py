"""Writes the documentation's generated pages: the scenario reference from the schema, the
exit statuses from their enum, the command reference from the parser.

    python docs/generate_reference.py          # write docs/reference/*.md
    python docs/generate_reference.py --check  # exit 1, naming each page that differs
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from controller_runtime import exit_status  # noqa: E402
from controller_runtime.cli import reference as cli_reference  # noqa: E402
from controller_runtime.scenario import reference as scenario_reference  # noqa: E402

PAGES = {
    "docs/reference/scenario.md": scenario_reference.markdown,
    "docs/reference/exit-status.md": exit_status.markdown,
    "docs/reference/cli.md": cli_reference.markdown,
}


def main(argv: list[str]) -> int:
    stale = []
    for name, make in PAGES.items():
        path = ROOT / name
        text = make()
        if "--check" in argv:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {name}")
    for name in stale:
        print(f"{name} differs from what it is generated from: run python docs/generate_reference.py")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
