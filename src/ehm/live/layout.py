"""The Foxglove layout of the live view (``config/foxglove/ehm_live_layout.json``), built with
foxglove-sdk's layout types (no ROS import).

Left: the 3D panel (``/ehm/live/scene`` in ``base_link``) over the tipping indicator. Right, in tabs:

- *tracking*: x − x_p [mm] per cylinder, x and x_p [mm], the controller's x − x_r [mm];
- *actuation*: valve commands and saturation, head and rod pressures [bar], pump flow [L/min] with the
  load-sensing and supply pressures [bar];
- *topics*: the raw messages of the graph's cylinder states and controller state.

Series index the cylinders in the graph's order (the arm: boom, arm, tilt; the rig: its one cylinder).
"""

from __future__ import annotations

import json

from ehm.live.model import SCENE_TOPIC, TF_TOPIC, TRACKING_TOPIC

#: Shipped layout (repository-relative).
LAYOUT_FILE = "config/foxglove/ehm_live_layout.json"
#: Labels of the series by cylinder index (arm order; the rig has only index 0).
CYLINDER_LABELS = ("boom (rig: cylinder)", "arm", "tilt")
#: Series colours by cylinder index.
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c")


def _series(fl, field: str, what: str, dashed: bool = False):
    return [fl.PlotSeries(value=f"{TRACKING_TOPIC}.{field}[{i}]", label=f"{what} {CYLINDER_LABELS[i]}",
                          color=COLOURS[i], line_style="dashed" if dashed else None)
            for i in range(len(CYLINDER_LABELS))]


def _plot(fl, title: str, paths, y_label=None):
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=paths, show_legend=True, legend_display="top"))


def build_layout():
    """The layout as a ``foxglove.layouts.Layout``."""
    import foxglove.layouts as fl

    t = TRACKING_TOPIC
    three_d = fl.ThreeDeePanel(title="arm (base_link)", config=fl.ThreeDeeConfig(
        follow_tf="base_link", follow_mode="follow-pose",
        camera_state=fl.ThreeDeeCameraState(distance=5.0, perspective=True, phi=70.0, theta_offset=-90.0,
                                            target_offset=(1.2, 0.0, 1.0)),
        topics={SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                TF_TOPIC: fl.BaseRendererBaseSettings(visible=True)}))
    tipping = fl.IndicatorPanel(title="tipping state", config=fl.IndicatorConfig(
        path=f"{t}.tipping_state", style="background",
        rules=[fl.IndicatorRule(raw_value="tipping", operator="=", color="#e6194b", label="TIPPING"),
               fl.IndicatorRule(raw_value="warning", operator="=", color="#f2c80f", label="warning"),
               fl.IndicatorRule(raw_value="stable", operator="=", color="#3cb44b", label="stable")],
        fallback_color="#888888", fallback_label="no tipping model (rig)"))
    margin = _plot(fl, "tipping margin: centre of mass behind the front axle [m]",
                   [fl.PlotSeries(value=f"{t}.tipping_margin_m", label="margin [m]", color="#e6194b")])
    tracking = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot(fl, "tracking error x − x_p [mm]", _series(fl, "error_mm", "x − x_p"))),
        fl.SplitItem(content=_plot(fl, "position x (solid) and planned x_p (dashed) [mm]",
                                   _series(fl, "position_mm", "x") + _series(fl, "planned_mm", "x_p", True))),
        fl.SplitItem(content=_plot(fl, "controller error x − x_r [mm]",
                                   _series(fl, "controller_error_mm", "x − x_r"))),
    ])
    actuation = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot(fl, "valve commands", _series(fl, "command", "u"))),
        fl.SplitItem(content=_plot(fl, "saturated (1 = valve command at its limit)",
                                   _series(fl, "saturated", "saturated"))),
        fl.SplitItem(content=_plot(fl, "chamber pressures: head (solid), rod (dashed) [bar]",
                                   _series(fl, "head_pressure_bar", "head") +
                                   _series(fl, "rod_pressure_bar", "rod", True))),
        fl.SplitItem(content=_plot(fl, "pump flow [L/min], load-sensing and supply pressure [bar]", [
            fl.PlotSeries(value=f"{t}.pump_flow_l_per_min", label="pump flow [L/min]", color="#911eb4"),
            fl.PlotSeries(value=f"{t}.load_sensing_pressure_bar", label="LS pressure [bar]", color="#46f0f0"),
            fl.PlotSeries(value=f"{t}.supply_pressure_bar", label="supply pressure [bar]", color="#f032e6",
                          line_style="dashed")])),
    ])
    topics = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=fl.RawMessagesPanel(config=fl.RawMessagesConfig(topic_path="/ehm/cylinder_states",
                                                                             expansion="all"))),
        fl.SplitItem(content=fl.RawMessagesPanel(config=fl.RawMessagesConfig(topic_path="/ehm/controller_state",
                                                                             expansion="all"))),
    ])
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=4, content=three_d),
        fl.SplitItem(proportion=1, content=tipping),
        fl.SplitItem(proportion=1, content=margin),
    ])
    right = fl.TabContainer(tabs=[fl.TabItem(title="tracking", content=tracking),
                                  fl.TabItem(title="actuation", content=actuation),
                                  fl.TabItem(title="topics", content=topics)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=left), fl.SplitItem(proportion=1, content=right)]))


def layout_json() -> str:
    """The layout as the JSON text shipped in :data:`LAYOUT_FILE` (indented, keys as the SDK writes them)."""
    return json.dumps(json.loads(build_layout().to_json()), indent=1) + "\n"


def referenced_topics(layout: dict) -> set[str]:
    """Topics a layout's panels read (from their series' values, paths and topic settings)."""
    out: set[str] = set()

    def walk(o):
        if isinstance(o, dict):
            for k, v in o.items():
                if k in ("value", "path", "topicPath") and isinstance(v, str) and v.startswith("/"):
                    out.add(v.split(".")[0].split("[")[0])
                elif k == "topics" and isinstance(v, dict):
                    out.update(v)
                walk(v)
        elif isinstance(o, list):
            for v in o:
                walk(v)

    walk(layout)
    return out
