"""The Foxglove layout for every acv log (and `acv replay --foxglove`), built with foxglove-sdk's
own layout API so its JSON is what the app imports: a 3D panel following the craft (frame `acv`
of /tf) with the reference and the flown path, the position errors, the commands, the sliding
surfaces, and the run's log. It fits every built-in scenario: nothing in it names one.

    python docs/foxglove/make_layout.py      # writes docs/foxglove/acv.json

Foxglove: Layouts -> Import from file -> docs/foxglove/acv.json, then open any log of acv."""

from __future__ import annotations

import json
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent / "acv.json"
TICK = "/acv/tick"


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
        topics={"/acv/reference_path": scene(visible=True), "/acv/flown_path": scene(visible=True)}))
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot("position error [m]", [("x_e", "x_e"), ("y_e", "y_e")])),
        fl.SplitItem(content=_plot("commands: thrust [N] (0..T_max), rudder [rad] (+-delta_max)",
                                   [("thrust", "thrust T"), ("delta", "rudder delta")])),
        fl.SplitItem(content=_plot("sliding surfaces", [("s1", "s1 (|S|)"), ("s2", "s2 (S2)")])),
    ])
    log = fl.LogPanel(title="run log", config=fl.LogConfig(topic_to_render="/acv/log"))
    left = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=3, content=three_d),
                                                        fl.SplitItem(proportion=1, content=log)])
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=left), fl.SplitItem(proportion=2, content=plots)]))
    return json.dumps(json.loads(layout.to_json()), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    OUT.write_text(layout_json())
    print(f"wrote {OUT}", file=sys.stderr)
