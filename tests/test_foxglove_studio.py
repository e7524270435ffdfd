"""The layout in the app a user opens it in: Foxglove Studio 1.48's web build (npm
@foxglove/studio-base 1.48.0 with React 17, assembled in tests/js/studio as Studio's own web
package does), served locally, in Debian's headless Chromium, reading a real `acv sim` log from a
URL (tests/helpers/range_server.py serves byte ranges as Studio's remote-file source reads them).
docs/foxglove/acv-studio.json loads: both paths are drawn in the 3D panel (their colours counted
in its canvas), and the page and the data source's Problems tab list nothing. The foxglove-sdk
format beside it (docs/foxglove/acv.json) is not one Studio reads, which is why both are shipped.
Skipped where Chromium or the npm packages are missing (`make test` installs both)."""

from __future__ import annotations

import json
import shutil
import subprocess
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, acv_run
from helpers.range_server import serve

from controller_runtime.log.messages import FLOWN_COLOR, REFERENCE_COLOR
from controller_runtime.log.reader import read_run

STUDIO = ROOT / "tests" / "js" / "studio"
CHROMIUM = shutil.which("chromium")
MISSING = ("no Chromium (apt-get install chromium)" if CHROMIUM is None else
           "no Foxglove Studio (npm ci --prefix tests/js/studio)" if not (
               STUDIO / "node_modules" / "@foxglove" / "studio-base" / "assets" / "index.js").is_file() or
           not shutil.which("node") else None)
pytestmark = [pytest.mark.slow, pytest.mark.skipif(MISSING is not None, reason=MISSING or "")]
DOCS = ROOT / "docs" / "foxglove"
MIN_PIXELS = 60  # of each path's colour in the 3D panel's canvas (a 1-2 px line: 133 and 252 seen)


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("studio") / "vehicle.mcap"
    assert acv_run("sim", "--scenario", "vehicle", "--duration", "20", "--out", str(path)).returncode == 0
    return path


def _rfc3339(ns: int) -> str:
    return datetime.fromtimestamp(ns // 10**9, UTC).strftime("%Y-%m-%dT%H:%M:%S") + f".{ns % 10**9:09d}Z"


def _colour_pixels(png: Path, box: dict, rgb: tuple[float, float, float]) -> int:
    from PIL import Image

    image = np.asarray(Image.open(png).convert("RGB"), dtype=np.int32)
    x0, y0 = int(box["x"]), int(box["y"])
    crop = image[y0:y0 + int(box["height"]), x0:x0 + int(box["width"])]
    target = np.array([round(255 * c) for c in rgb])
    return int((np.abs(crop - target).sum(axis=2) < 60).sum())


def _open(layout: Path, log: Path, shot: Path, until=lambda png, boxes: False, canvas_wait: float = 90) -> dict:
    """Studio on `layout` and `log`, at the log's last tick (the whole flown path); `until(png,
    boxes)` says when the screenshot shows what is waited for. Returns the driver's report."""
    server, port = serve({"run.mcap": log, "layout.json": layout}, STUDIO)
    try:
        end = _rfc3339(int(read_run(log).tick_log_ns[-1]))
        url = (f"http://127.0.0.1:{port}/index.html?layoutId=acv&ds=remote-file"
               f"&ds.url=http://127.0.0.1:{port}/files/run.mcap&time={end}")
        driver = subprocess.Popen(["node", str(STUDIO / "open_layout.mjs"), url, str(shot), str(canvas_wait)],
                                  stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env={"CHROMIUM": CHROMIUM, "PATH": "/usr/bin:/bin"})
        for line in driver.stdout:
            if not line.startswith("shot "):
                report = json.loads(line)
                break
            driver.stdin.write("done\n" if until(shot, json.loads(line[5:])) else "again\n")
            driver.stdin.flush()
        else:
            raise AssertionError(f"the driver ended without a report: {driver.communicate(timeout=30)[1][-3000:]}")
        driver.communicate(timeout=60)
        return report
    finally:
        server.shutdown()


def _path_pixels(png: Path, boxes: list[dict]) -> dict[str, int]:
    """Pixels of each path's colour in the largest canvas (the 3D panel's; the plots are small)."""
    if not boxes:
        return {"reference": 0, "flown": 0}
    box = max(boxes, key=lambda b: b["width"] * b["height"])
    return {"reference": _colour_pixels(png, box, REFERENCE_COLOR), "flown": _colour_pixels(png, box, FLOWN_COLOR)}


def test_studio_draws_both_paths_of_the_layout_and_lists_no_problem(log, tmp_path):
    shot = tmp_path / "studio.png"
    report = _open(DOCS / "acv-studio.json", log, shot,
                   lambda png, boxes: min(_path_pixels(png, boxes).values()) >= MIN_PIXELS)
    assert report["title"].endswith("Foxglove Studio"), report["title"]
    counts = _path_pixels(shot, report["canvases"])
    assert min(counts.values()) >= MIN_PIXELS, f"the 3D panel does not show both paths: {counts} ({shot})"
    assert report["errors"] == [], report["errors"]
    assert report["problems"] == "No problems found", report["problems"]


def test_the_foxglove_sdk_format_is_not_what_studio_imports(log, tmp_path):
    shot = tmp_path / "sdk.png"
    report = _open(DOCS / "acv.json", log, shot, canvas_wait=20)  # the good layout draws within a few seconds
    assert min(_path_pixels(shot, report["canvases"]).values()) < MIN_PIXELS or report["errors"], \
        "Studio 1.48 drew foxglove-sdk's format: one layout file would do"
