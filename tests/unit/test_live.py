"""The live view without ROS (issue 19, item 1): the tracking values, the arm's 3D scene as Foxglove
messages (decoded again with protobuf from the schema the SDK advertises), the shipped layout."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ehm.config import REPO_ROOT
from ehm.description import names as N
from ehm.live.layout import LAYOUT_FILE, layout_json, referenced_topics
from ehm.live.model import SCENE_TOPIC, TF_TOPIC, TRACKING_TOPIC, LiveModel
from ehm.live.scene import DEFAULT_ARM, ENTITY_IDS, default_scene, load_scene, scene_from_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from live_client import protobuf_decoder  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    return load_scene(*DEFAULT_ARM)


def _decode(msg):
    schema = type(msg).get_schema()
    assert schema.encoding == "protobuf"
    return protobuf_decoder(schema.name, bytes(schema.data))(msg.encode())


# ------------------------------------------------------------------------------------------ tracking
def test_tracking_is_none_before_the_first_state():
    assert LiveModel().tracking() is None


def test_tracking_error_uses_the_planned_sample_continued_to_the_state_time():
    m = LiveModel()
    # planner sample at t_k = 1.00 s: x_p = 0.2 m, v = 0.05 m/s, a = -0.4 m/s²; state 7 ms later
    m.on_planned(1_000_000_000, ["c"], [0.2], [0.05], [-0.4])
    m.on_state(1_007_000_000, ["c"], [0.2006], [0.04])
    dt = 0.007
    xp = 0.2 + 0.05 * dt + 0.5 * -0.4 * dt * dt          # closed form of a constant-acceleration segment
    tr = m.tracking()
    assert tr["timestamp"] == {"sec": 1, "nsec": 7_000_000}
    assert tr["planned_mm"][0] == pytest.approx(1e3 * xp, rel=1e-12)
    assert tr["error_mm"][0] == pytest.approx(1e3 * (0.2006 - xp), rel=1e-9)
    assert tr["planned_age_ms"] == pytest.approx(7.0)
    # a newer sample arrives before the state it is paired with: the state keeps the sample before it
    m.on_planned(1_010_000_000, ["c"], [0.3], [0.0], [0.0])
    assert m.tracking()["planned_mm"][0] == pytest.approx(1e3 * xp, rel=1e-12)
    m.on_state(1_012_000_000, ["c"], [0.3], [])
    assert m.tracking()["error_mm"][0] == pytest.approx(0.0, abs=1e-9)
    # a state older than every sample has no planned value (no extrapolation backwards)
    m.on_state(999_000_000, ["c"], [0.2], [])
    assert "error_mm" not in m.tracking()


def test_tracking_sends_nan_as_null():
    m = LiveModel()
    m.on_state(0, ["c"], [0.1])
    m.on_controller([math.nan], [0.0], [False])
    tr = m.tracking()
    assert tr["controller_error_mm"] == [None]
    json.dumps(tr, allow_nan=False)


def test_tracking_converts_pressures_flows_and_keeps_the_tipping_state(scene):
    m = LiveModel()
    m.on_state(0, ["boom", "arm", "tilt"], [0.2, 0.2, 0.2])
    m.on_hydraulics([100e5, 50e5, 20e5], [10e5, 5e5, 2e5], 180e5, 1e-3, 150e5, 1234.0)
    m.on_controller([1e-4, -2e-4, 0.0], [0.1, 0.2, 0.3], [False, True, False])
    m.tipping = scene.tipping([0.2, 0.2, 0.2], m.tipping_moment)
    tr = m.tracking()
    assert tr["head_pressure_bar"] == pytest.approx([100.0, 50.0, 20.0])
    assert tr["rod_pressure_bar"] == pytest.approx([10.0, 5.0, 2.0])
    assert tr["pump_flow_l_per_min"] == pytest.approx(60.0)              # 1 L/s
    assert tr["load_sensing_pressure_bar"] == pytest.approx(150.0)
    assert tr["controller_error_mm"] == pytest.approx([0.1, -0.2, 0.0])
    assert tr["command"] == [0.1, 0.2, 0.3] and tr["saturated"] == [False, True, False]
    assert tr["tipping_state"] in ("stable", "warning", "tipping")
    json.dumps(tr, allow_nan=False)   # what the JSON channel carries


def test_tracking_of_a_rig_without_pump_has_no_nan_on_the_channel():
    m = LiveModel()
    m.on_state(0, ["cylinder"], [0.1])
    m.on_hydraulics([1e6], [1e5], 1e7, math.nan, math.nan, 0.0)
    tr = m.tracking()
    assert tr["pump_flow_l_per_min"] is None and tr["load_sensing_pressure_bar"] is None
    json.dumps(tr, allow_nan=False)


# --------------------------------------------------------------------------------------------- scene
def test_scene_has_every_entity_in_base_link_and_decodes_with_the_advertised_schema(scene):
    x = [0.25, 0.2, 0.15]
    up = _decode(scene.update(x, 2_500_000_000))
    ids = [e.id for e in up.entities]
    assert sorted(ids) == sorted(ENTITY_IDS)
    for e in up.entities:
        assert e.frame_id == N.BASE_FRAME
        assert (e.timestamp.seconds, e.timestamp.nanos) == (2, 500_000_000)
    by = {e.id: e for e in up.entities}
    assert len(by["cylinders"].cylinders) == 6                       # barrel + rod of each cylinder
    assert len(by["links"].cubes) == 3                               # boom, arm, tool
    assert len(by["payload"].spheres) == 1
    assert len(by["tipping"].texts) == 1 and len(by["tipping"].lines) == 1


def test_scene_cylinders_and_payload_are_where_the_marker_descriptions_put_them(scene):
    x = np.array([0.3, 0.1, 0.4])
    specs = {(s.ns, s.id): s for s in scene.markers.markers(x)}
    by = {e.id: e for e in _decode(scene.update(x, 0)).entities}
    for j, c in enumerate(by["cylinders"].cylinders):
        s = specs[("cylinders", j)]
        assert [c.pose.position.x, c.pose.position.y, c.pose.position.z] == pytest.approx(s.position, abs=1e-12)
        assert [c.size.x, c.size.y, c.size.z] == pytest.approx(s.scale, abs=1e-12)
    pay = by["payload"].spheres[0].pose.position
    P = scene.tree.link_poses(x)[N.PAYLOAD_FRAME][:3, 3]
    assert [pay.x, pay.y, pay.z] == pytest.approx(P, abs=1e-12)


def test_scene_tool_tip_is_the_kinematics_forward_pose(scene):
    for x in ([0.1, 0.1, 0.1], [0.3, 0.35, 0.05], [0.44, 0.02, 0.4]):
        pose = scene.tree.kinematics.forward(np.array(x))
        assert scene.tool_tip(x) == pytest.approx((pose.x, pose.z), abs=1e-12)


def test_scene_tool_paths_grow_as_the_tool_moves(scene):
    s = load_scene(*DEFAULT_ARM)
    for k in range(20):
        x = [0.2 + 0.005 * k, 0.2, 0.2]
        s.offer_tool_poses(s.tool_tip(x), (1.0 + 0.01 * k, 0.5))
    lines = {e.id: e for e in _decode(s.update([0.3, 0.2, 0.2], 0)).entities}["tool_path"].lines
    assert len(lines) == 2 and all(len(ln.points) == 20 for ln in lines)   # measured and desired
    assert lines[1].points[-1].x == pytest.approx(1.19) and lines[1].points[-1].z == pytest.approx(0.5)


def test_scene_tipping_colour_follows_the_moment(scene):
    x = [0.2, 0.2, 0.2]
    p = scene.markers.params
    W = scene.tree.total_mass * scene.tree.dynamics.gravity_acceleration
    for moment, state, colour in ((-1.0 * W, "stable", p.stable_colour),
                                  (-0.5 * p.tipping_warning_margin * W, "warning", p.warning_colour),
                                  (0.1 * W, "tipping", p.tipping_colour)):
        assert scene.tipping(x, moment).state == state
        tip = {e.id: e for e in _decode(scene.update(x, 0, moment)).entities}["tipping"]
        sph = tip.spheres[0]
        assert (sph.color.r, sph.color.g, sph.color.b, sph.color.a) == pytest.approx(colour)
        assert tip.texts[0].text.startswith(state)
        assert sph.pose.position.x == pytest.approx(moment / W)      # the effective centre of mass


def test_scene_frame_transforms_are_the_trees(scene):
    x = [0.2, 0.3, 0.1]
    tf = _decode(scene.frame_transforms(x, 0))
    want = list(scene.tree.static_transforms()) + list(scene.tree.transforms(x))
    assert [(t.parent_frame_id, t.child_frame_id) for t in tf.transforms] == [(t.parent, t.child) for t in want]
    for got, t in zip(tf.transforms, want):
        assert [got.translation.x, got.translation.y, got.translation.z] == pytest.approx(t.translation, abs=1e-12)


def test_scene_rejects_bad_states(scene):
    with pytest.raises(ValueError, match="3 finite"):
        scene.update([0.1, 0.2], 0)
    with pytest.raises(ValueError, match="3 finite"):
        scene.update([0.1, math.nan, 0.2], 0)


def test_scene_source_is_the_arm_only():
    assert default_scene(["cylinder"]) is None
    assert default_scene(["boom", "arm", "tilt"]) is not None
    from ehm.sim.scenario import expand_variants, load_scenario_mapping

    rig = next(iter(expand_variants(load_scenario_mapping("config/scenarios/case1_constrained.yaml")).values()))
    assert scene_from_scenario(rig)(["cylinder"]) is None
    arm = next(iter(expand_variants(load_scenario_mapping("config/scenarios/arm_square.yaml")).values()))
    assert scene_from_scenario(arm)(["boom", "arm", "tilt"]) is not None


# -------------------------------------------------------------------------------------------- layout
def test_shipped_layout_is_the_built_one_and_reads_the_live_channels():
    shipped = (REPO_ROOT / LAYOUT_FILE).read_text()
    assert shipped == layout_json(), "regenerate with scripts/live.py --write-layout " + LAYOUT_FILE
    topics = referenced_topics(json.loads(shipped))
    assert {TRACKING_TOPIC, SCENE_TOPIC, TF_TOPIC, "/ehm/cylinder_states"} <= topics
    panels = set()

    def walk(o):
        if isinstance(o, dict):
            if o.get("type") == "panel":
                panels.add(o["panelType"])
            for v in o.values():
                walk(v)
        elif isinstance(o, list):
            for v in o:
                walk(v)

    walk(json.loads(shipped))
    assert {"ThreeDee", "Plot", "Indicator", "RawMessages"} <= panels
