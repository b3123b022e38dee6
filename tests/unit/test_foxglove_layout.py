"""Tests of maglev_bringup/config/foxglove_layout.json, the Foxglove layout of the stack.

The file is what Foxglove's "Import layout" reads (its LayoutData: ``configById``, ``layout``,
``globalVariables``, ``userNodes``); every topic it names is a topic of docs/interface.md's
topic table or one of the display topics.
"""

import json
import pathlib
import re

import pytest

from maglev_description.machine import COIL_NAMES

ROOT = pathlib.Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "src" / "maglev_bringup" / "config" / "foxglove_layout.json"
INTERFACE = ROOT / "docs" / "interface.md"
#: The display topics (docs/interface.md, "Planned"), not yet in the topic table.
DISPLAY_TOPICS = {"/maglev/markers": "visualization_msgs/msg/MarkerArray",
                  "/maglev/markers/estimate": "visualization_msgs/msg/MarkerArray"}
#: The message paths a plot may take on a topic of each type.
FIELDS = {"geometry_msgs/msg/PoseStamped": r"\.pose\.(position\.[xyz]|orientation\.[xyzw])",
          "std_msgs/msg/Float64MultiArray": r"\.data\[(\d+)\]"}
PANEL_TYPES = {"3D", "Plot", "DiagnosticSummary"}


def topic_table(text: str) -> dict:
    """{topic: type} of the table under "## Topics" whose header is ``| topic | type |``; a
    ``…/x`` in a row's first cell continues the cell's previous topic."""
    section = text.split("\n## Topics\n", 1)[1].split("\n## ", 1)[0]
    lines = section.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| topic | type |"))
    out = {}
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        previous = None
        for name in re.findall(r"`([^`]+)`", cells[0]):
            if name.startswith("…") and previous is not None:
                name = previous + name[1:]
            assert name.startswith("/"), line
            out[name] = cells[1]
            previous = name
    return out


@pytest.fixture(scope="module")
def layout():
    return json.loads(LAYOUT.read_text())


@pytest.fixture(scope="module")
def topics():
    return topic_table(INTERFACE.read_text())


def panel_ids(node, panels):
    """The panel ids of a layout tree (a panel id, or {first, second, direction}), with the
    trees of any Tab panel's tabs."""
    if isinstance(node, str):
        found = [node]
        for tab in panels.get(node, {}).get("tabs", []):
            found += panel_ids(tab["layout"], panels)
        return found
    assert set(node) >= {"first", "second", "direction"}, node
    assert node["direction"] in ("row", "column"), node
    assert 0 < node.get("splitPercentage", 50) < 100, node
    return panel_ids(node["first"], panels) + panel_ids(node["second"], panels)


def message_paths(value):
    """Every string and dict key in ``value`` that starts with "/" (a topic or message path)."""
    if isinstance(value, str):
        return [value] if value.startswith("/") else []
    if isinstance(value, dict):
        return ([k for k in value if k.startswith("/")]
                + [p for v in value.values() for p in message_paths(v)])
    if isinstance(value, list):
        return [p for v in value for p in message_paths(v)]
    return []


def test_the_topic_table_is_read():
    """The parser finds the table's rows, the abbreviated ``…/ack`` one expanded."""
    table = topic_table(INTERFACE.read_text())
    assert table["/maglev/coil_currents"] == "std_msgs/msg/Float64MultiArray"
    assert table["/maglev/pose/truth"] == "geometry_msgs/msg/PoseStamped"
    assert "/maglev/driver/coil_faults/ack" in table and "/diagnostics" in table


def test_the_file_is_a_layout(layout):
    """A JSON object with LayoutData's keys: configById and layout, globalVariables and
    userNodes (objects); every panel id is ``<known type>!<suffix>``."""
    assert isinstance(layout, dict)
    assert {"configById", "layout", "globalVariables", "userNodes"} <= set(layout)
    assert all(isinstance(layout[k], dict) for k in ("configById", "globalVariables",
                                                     "userNodes"))
    for pid, config in layout["configById"].items():
        kind, _, suffix = pid.partition("!")
        assert kind in PANEL_TYPES and suffix and isinstance(config, dict), pid


def test_every_panel_of_the_tree_is_configured_and_every_configured_panel_is_shown(layout):
    """The layout tree's panel ids are the keys of configById, each once."""
    ids = panel_ids(layout["layout"], layout["configById"])
    assert len(ids) == len(set(ids))
    assert set(ids) == set(layout["configById"])


def test_every_topic_named_is_one_of_the_stack(layout, topics):
    """Every topic a panel names is in docs/interface.md's topic table or a display topic, and
    every message path on it is a field of its type (an array index within the 14 coils)."""
    known = {**topics, **DISPLAY_TOPICS}
    paths = message_paths(layout["configById"])
    assert paths
    for path in paths:
        topic, dot, rest = path.partition(".")
        assert topic in known, path
        if dot:
            match = re.fullmatch(FIELDS[known[topic]], dot + rest)
            assert match, path
            if "[" in path:
                assert int(match.group(1)) < len(COIL_NAMES), path


def test_the_3d_panel_shows_both_marker_topics_in_maglev_base(layout):
    """The 3D panel follows maglev_base and shows /maglev/markers and /maglev/markers/estimate."""
    (config,) = [c for p, c in layout["configById"].items() if p.startswith("3D!")]
    assert config["followTf"] == "maglev_base"
    assert {t for t, v in config["topics"].items() if v["visible"]} == set(DISPLAY_TOPICS)


def test_every_axis_has_a_plot_of_the_pose_against_the_reference(layout):
    """Six pose plots, one per axis x y z (position) and roll pitch yaw (quaternion x y z),
    each with the truth, the estimate and the reference of that component."""
    plots = [c["paths"] for p, c in layout["configById"].items() if p.startswith("Plot!")]
    components = [f"position.{a}" for a in "xyz"] + [f"orientation.{a}" for a in "xyz"]
    for component in components:
        (series,) = [s for s in plots if s[0]["value"].endswith(component)]
        values = {s["value"] for s in series}
        assert {f"{t}.pose.{component}" for t in (
            "/maglev/pose/truth", "/maglev/pose/estimate", "/maglev/reference")} <= values
        assert all(v.endswith(component) for v in values)


def test_the_coil_currents_plot_has_the_fourteen_coils_in_order_by_name(layout):
    """One plot of /maglev/coil_currents.data[0..13], labelled A A' ... J in the coil order."""
    (series,) = [c["paths"] for c in layout["configById"].values() if any(
        s["value"].startswith("/maglev/coil_currents.") for s in c.get("paths", []))]
    assert [s["value"] for s in series] == [f"/maglev/coil_currents.data[{k}]"
                                            for k in range(len(COIL_NAMES))]
    assert [s["label"] for s in series] == list(COIL_NAMES)
    assert all(s["enabled"] for s in series)


def test_a_diagnostics_panel_reads_diagnostics(layout):
    """A DiagnosticSummary panel renders /diagnostics."""
    (config,) = [c for p, c in layout["configById"].items() if p.startswith("DiagnosticSummary!")]
    assert config["topicToRender"] == "/diagnostics"
