"""docs/foxglove/acv-studio.json and acv.json, the Foxglove layout the README names in Foxglove
Studio's format and foxglove-sdk's: what their generator writes, and every topic and message field
each shows present in a log of each kind of built-in scenario (paper and vehicle modes), so it fits
them all. Studio opening the layout is tests/test_foxglove_studio.py."""

from __future__ import annotations

import importlib.util
import json
import re

import pytest
from conftest import ROOT, acv_run

from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.log.reader import read_run

LAYOUT = ROOT / "docs" / "foxglove" / "acv.json"
STUDIO_LAYOUT = ROOT / "docs" / "foxglove" / "acv-studio.json"


def _walk(node, found: list[str]) -> list[str]:
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("value", "topicToRender") and isinstance(value, str):
                found.append(value)
            if key == "topics" and isinstance(value, dict):
                found.extend(value)
            _walk(value, found)
    elif isinstance(node, list):
        for item in node:
            _walk(item, found)
    return found


def test_the_layout_file_is_what_its_generator_writes():
    spec = importlib.util.spec_from_file_location("make_layout", ROOT / "docs" / "foxglove" / "make_layout.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert LAYOUT.read_text() == module.layout_json(), "run python docs/foxglove/make_layout.py"
    assert STUDIO_LAYOUT.read_text() == module.studio_layout_json(), "run python docs/foxglove/make_layout.py"


@pytest.mark.parametrize("layout_file", [LAYOUT, STUDIO_LAYOUT], ids=["sdk", "studio"])
@pytest.mark.parametrize("scenario", ["paper", "vehicle_figure_eight"])
def test_every_topic_and_field_of_the_layout_is_in_the_log(tmp_path, scenario, layout_file):
    log = tmp_path / f"{scenario}.mcap"
    assert acv_run("sim", "--scenario", scenario, "--duration", "3", "--out", str(log)).returncode == 0
    record = read_run(log)
    layout = json.loads(layout_file.read_text())
    shown = _walk(layout, [])
    assert len(shown) >= 9
    for path in shown:
        topic, _, field = re.match(r"(/[\w/]+)(\.?)(\w*)", path).groups()
        assert topic in record.topics, f"{topic} is no channel of a {scenario} log"
        assert record.counts.get(topic, 0) > 0 or topic == "/acv/log", f"{topic} is empty in a {scenario} log"
        if field:
            assert topic == "/acv/tick" and field in TICK_FIELDS, path
    assert json.dumps(layout).count('"followTf": "acv"') == 1  # the frame /tf gives the craft
