"""The Foxglove layout for every acv log (and `acv replay --foxglove`): a 3D panel following the
craft (frame `acv` of /tf) with the reference and the flown path, the position errors, the
commands, the sliding surfaces, and the run's log. It fits every built-in scenario: nothing in it
names one. Written in two formats from one description:

- docs/foxglove/acv-studio.json: the layout data Foxglove Studio (1.x, the open-source app, and
  its web build) imports: `configById` of panels keyed "Type!id" and a `layout` tree of splits
  (tests/test_foxglove_studio.py opens it in Studio 1.48's web build);
- docs/foxglove/acv.json: foxglove-sdk's layout API's JSON, which the current Foxglove app takes.

    python docs/foxglove/make_layout.py      # writes both

Foxglove: Layouts -> Import from file -> one of them, then open any log of acv."""

from __future__ import annotations

import json
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent / "acv.json"
STUDIO_OUT = OUT.with_name("acv-studio.json")
TICK = "/acv/tick"
PLOTS = (("position error [m]", [("x_e", "x_e"), ("y_e", "y_e")]),
         ("commands: thrust [N] (0..T_max), rudder [rad] (+-delta_max)", [("thrust", "thrust T"),
                                                                          ("delta", "rudder delta")]),
         ("sliding surfaces", [("s1", "s1 (|S|)"), ("s2", "s2 (S2)")]))
PATHS = ("/acv/reference_path", "/acv/flown_path")


def _plot(title: str, fields: list[tuple[str, str]]):
    import foxglove.layouts as fl

    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{TICK}.{name}", label=label, enabled=True, timestamp_method="receiveTime")
               for name, label in fields], show_legend=True, legend_display="top", is_synced=True,
        x_axis_val="timestamp"))


def layout_json() -> str:
    import foxglove.layouts as fl

    scene = fl.BaseRendererSceneUpdateTopicSettings
    three_d = fl.ThreeDeePanel(title="craft", config=fl.ThreeDeeConfig(
        follow_tf="acv", fixed_frame="world", follow_mode="follow-position",
        topics={topic: scene(visible=True) for topic in PATHS}))
    plots = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=_plot(title, fields))
                                                         for title, fields in PLOTS])
    log = fl.LogPanel(title="run log", config=fl.LogConfig(topic_to_render="/acv/log"))
    left = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=3, content=three_d),
                                                        fl.SplitItem(proportion=1, content=log)])
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=left), fl.SplitItem(proportion=2, content=plots)]))
    return json.dumps(json.loads(layout.to_json()), indent=2, sort_keys=True) + "\n"


def studio_layout_json() -> str:
    """The same layout as Foxglove Studio's layout data: panels by "Type!id" (3D, Plot, RosOut:
    Studio's log panel) with their configs, in a tree of splits given in percent."""
    configs = {"3D!craft": {"foxglovePanelTitle": "craft", "followTf": "acv", "followMode": "follow-position",
                            "topics": {topic: {"visible": True} for topic in PATHS}},
               "RosOut!runlog": {"foxglovePanelTitle": "run log", "topicToRender": "/acv/log", "searchTerms": [],
                                 "minLogLevel": 1}}
    for i, (title, fields) in enumerate(PLOTS):
        configs[f"Plot!plot{i}"] = {
            "foxglovePanelTitle": title, "paths": [{"value": f"{TICK}.{name}", "label": label, "enabled": True,
                                                    "timestampMethod": "receiveTime"} for name, label in fields],
            "showLegend": True, "legendDisplay": "top", "isSynced": True, "xAxisVal": "timestamp"}
    plots = {"direction": "column", "first": "Plot!plot0", "splitPercentage": 100 / 3,
             "second": {"direction": "column", "first": "Plot!plot1", "second": "Plot!plot2", "splitPercentage": 50}}
    left = {"direction": "column", "first": "3D!craft", "second": "RosOut!runlog", "splitPercentage": 75}
    data = {"configById": configs, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": {"direction": "row", "first": left, "second": plots, "splitPercentage": 60}}
    return json.dumps(data, indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    OUT.write_text(layout_json())
    STUDIO_OUT.write_text(studio_layout_json())
    print(f"wrote {OUT} and {STUDIO_OUT}", file=sys.stderr)
