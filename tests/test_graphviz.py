"""Tests of the Graphviz drawings of Drake diagrams (mmvs_drake.experiments.graphviz)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import pytest
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Demultiplexer,
    Gain,
    Integrator,
    LogVectorOutput,
    Multiplexer,
    PassThrough,
)

from mmvs_drake.experiments import graphviz
from mmvs_drake.experiments.graphviz import (
    DotNotFoundError,
    diagram_dot,
    effective_font_px,
    find_dot,
    svg_size_pt,
    write_subsystem_svgs,
    write_svg,
)

# ----------------------------------------------------------------------------- diagrams


def _station() -> Diagram:
    """plant → scene_graph → camera_pose (and a logger inside); exports v_ref, q, camera_pose."""
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", Integrator(2))
    scene_graph = b.AddNamedSystem("scene_graph", PassThrough(2))
    camera_pose = b.AddNamedSystem("camera_pose", Gain(1.0, 2))
    b.Connect(plant.get_output_port(), scene_graph.get_input_port())
    b.Connect(scene_graph.get_output_port(), camera_pose.get_input_port())
    LogVectorOutput(plant.get_output_port(), b).set_name("log_plant_state")
    b.ExportInput(plant.get_input_port(), "v_ref")
    b.ExportOutput(plant.get_output_port(), "q")
    b.ExportOutput(camera_pose.get_output_port(), "camera_pose")
    station = b.Build()
    station.set_name("station")
    return station


def _controller() -> Diagram:
    """estimator → pose_hold → kinematic_controller → split (one output unused) → compensator."""
    b = DiagramBuilder()
    estimator = b.AddNamedSystem("estimator", PassThrough(2))
    hold = b.AddNamedSystem("pose_hold", PassThrough(2))
    kinematic = b.AddNamedSystem("kinematic_controller", Gain(-1.0, 2))
    split = b.AddNamedSystem("split", Demultiplexer(2))
    compensator = b.AddNamedSystem("adaptive_compensator", Gain(2.0, 1))
    b.Connect(estimator.get_output_port(), hold.get_input_port())
    b.Connect(hold.get_output_port(), kinematic.get_input_port())
    b.Connect(kinematic.get_output_port(), split.get_input_port())
    b.Connect(split.get_output_port(0), compensator.get_input_port())
    b.ExportInput(estimator.get_input_port(), "features")
    b.ExportOutput(compensator.get_output_port(), "v_ref")
    controller = b.Build()
    controller.set_name("visual_servo_controller")
    return controller


def nested_diagram() -> Diagram:
    """The lead's layout: a station, a visual-servo controller, and loggers at the root."""
    b = DiagramBuilder()
    station = b.AddSystem(_station())
    controller = b.AddSystem(_controller())
    mux = b.AddNamedSystem("mux", Multiplexer([1, 1]))  # its second input stays open
    b.Connect(station.GetOutputPort("q"), controller.GetInputPort("features"))
    b.Connect(controller.GetOutputPort("v_ref"), mux.get_input_port(0))
    b.Connect(mux.get_output_port(), station.GetInputPort("v_ref"))
    for name in ("q", "camera_pose"):
        LogVectorOutput(station.GetOutputPort(name), b).set_name(f"log_{name}")
    LogVectorOutput(controller.GetOutputPort("v_ref"), b).set_name("log_v_ref")
    root = b.Build()
    root.set_name("mmvs_nested")
    return root


# ----------------------------------------------------------------------------- helpers


def _drawn(dot_text: str) -> tuple[dict[str, str], set[tuple[str, str, str, str]], list[str]]:
    """Names of the drawn systems by node id, wires as (from, port, to, port), and edge styles."""
    graph = graphviz._parse(dot_text)  # pydot, memoized (nested clusters are slow without)
    stack, names, wires, styles = [graph], {}, set(), []
    while stack:
        g = stack.pop()
        stack.extend(g.get_subgraphs())
        for node in g.get_nodes():
            bold = re.search(r"<B>(.*?)</B>", node.get("label") or "")
            if bold:
                names[node.get_name()] = bold.group(1)
        for edge in g.get_edges():
            src, sp = edge.get_source().split(":")[:2]
            dst, dp = edge.get_destination().split(":")[:2]
            wires.add((src, sp, dst, dp))
            styles.append(edge.get("style") or "")
    named = {(names.get(s, s), sp, names.get(d, d), dp) for s, sp, d, dp in wires}
    return names, named, styles


def _svg_texts(svg: str) -> list[str]:
    return [t.text or "" for t in ET.fromstring(svg).iter() if t.tag.endswith("text")]


# ----------------------------------------------------------------------------- DOT


def test_top_level_draws_the_children_and_their_wires_but_no_logger():
    root = nested_diagram()
    dot = diagram_dot(root)
    names, wires, _ = _drawn(dot)
    assert sorted(names.values()) == ["mux", "station", "visual_servo_controller"]
    assert "log_" not in dot.replace("(log_*)", "")
    assert "3 logging systems not drawn (log_*)" in dot
    expected = set()
    for (dst, u), (src, y) in root.connection_map().items():
        if not dst.get_name().startswith("log_"):
            expected.add((src.get_name(), f"y{int(y)}", dst.get_name(), f"u{int(u)}"))
    assert len(expected) == 3
    assert wires == expected
    # mux's second input is open, the station's camera_pose feeds only a logger.
    assert "2 unconnected ports not drawn" in dot
    assert ">camera_pose<" not in dot and ">q<" in dot


def test_deeper_drawing_opens_the_children_and_hides_by_name_and_pattern():
    dot = diagram_dot(
        nested_diagram(), max_depth=2, hide=["scene_graph", "mu*"], title="Fig. 3 check"
    )
    names, wires, _ = _drawn(dot)
    leaves = {"plant", "camera_pose", "estimator", "pose_hold", "kinematic_controller", "split"}
    assert leaves | {"adaptive_compensator"} <= set(names.values())
    assert not {"scene_graph", "mux", "log_plant_state"} & set(names.values())
    assert "4 logging systems not drawn" in dot  # three at the root, one inside the station
    assert "not drawn: mux, scene_graph" in dot
    assert "<B>Fig. 3 check</B>" in dot
    # Wires inside each child diagram between drawn systems.
    checked = 0
    for child in nested_diagram().GetSystems():
        if not isinstance(child, Diagram):
            continue
        for (dst, u), (src, y) in child.connection_map().items():
            if {src.get_name(), dst.get_name()} <= set(names.values()):
                assert (src.get_name(), f"y{int(y)}", dst.get_name(), f"u{int(u)}") in wires
                checked += 1
    # The controller's chain; each of the station's wires touches scene_graph or a logger.
    assert checked == 4
    assert not any("scene_graph" in w for wire in wires for w in wire)
    # Clusters carry the child diagrams' names.
    assert "<B>station</B>" in dot and "<B>visual_servo_controller</B>" in dot


def test_bypassed_system_becomes_a_dashed_wire():
    dot = diagram_dot(nested_diagram(), max_depth=2, bypass=["*_hold"])
    names, wires, styles = _drawn(dot)
    assert "pose_hold" not in names.values()
    assert ("estimator", "y0", "kinematic_controller", "u0") in wires
    assert styles.count("dashed") == 1
    assert "drawn as dashed wires: pose_hold" in dot


def test_a_chain_of_bypassed_systems_becomes_one_wire_and_loops_vanish():
    _, wires, styles = _drawn(
        diagram_dot(nested_diagram(), max_depth=2, bypass=["est*", "*_hold"])
    )
    into_kinematic = [w for w in wires if w[2:] == ("kinematic_controller", "u0")]
    assert len(into_kinematic) == 1
    assert re.fullmatch(r"s\d+in", into_kinematic[0][0])  # from the controller's input ports
    assert styles.count("dashed") == 1
    # station → controller → mux → station would be a wire from the station to itself.
    names, wires, styles = _drawn(
        diagram_dot(nested_diagram(), bypass=["visual_servo_controller", "mux"])
    )
    assert list(names.values()) == ["station"]
    assert wires == set() and styles == []


class _LongPortNames(LeafSystem):
    """One input and one output with MultibodyPlant-like long names."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("applied_generalized_force", 1)
        self.DeclareVectorOutputPort("mobile_manipulator_state", 1, self._calc_state)

    def _calc_state(self, context, output):
        output.SetFromVector(self.get_input_port().Eval(context))


def test_stacked_ports_make_narrower_blocks_than_drakes_two_columns():
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", _LongPortNames())
    integrator = b.AddNamedSystem("integrator", Integrator(1))
    b.Connect(plant.get_output_port(), integrator.get_input_port())
    b.Connect(integrator.get_output_port(), plant.get_input_port())
    diagram = b.Build()
    widths = {}
    for stacked in (True, False):
        dot = diagram_dot(diagram, stack_ports=stacked)
        label = re.search(r"<B>plant</B>.*?</TABLE>", dot, re.S).group(0)
        rows = re.findall(r"<TR>(.*?)</TR>", label, re.S)
        assert any('PORT="u0"' in r and 'PORT="y0"' in r for r in rows) is not stacked
        widths[stacked] = svg_size_pt(graphviz.dot_to_svg(dot))[0]
    assert widths[True] < widths[False] - 100


def test_unconnected_ports_can_be_kept():
    dot = diagram_dot(nested_diagram(), max_depth=2, hide_unconnected_ports=False)
    assert "unconnected port" not in dot
    split_label = re.search(r"<B>split</B>.*?</TABLE>", dot, re.S).group(0)
    assert split_label.count('PORT="y') == 2


# ----------------------------------------------------------------------------- flattened


def _port_node_ids(dot_text: str) -> set[str]:
    """Node ids of exported-port nodes (``s{N}in``, ``s{N}out``) anywhere in the DOT text."""
    return set(re.findall(r"\bs\d+(?:in|out)\b", dot_text))


def test_flattened_view_wires_block_to_block_through_the_export_boundaries():
    dot = diagram_dot(nested_diagram(), max_depth=2, flatten=True)
    names, wires, styles = _drawn(dot)
    leaves = {"plant", "camera_pose", "estimator", "pose_hold", "kinematic_controller", "split"}
    assert set(names.values()) == leaves | {"scene_graph", "adaptive_compensator", "mux"}
    assert _port_node_ids(dot) == set()
    assert "input ports" not in dot and "output ports" not in dot
    # station.q (the plant's output) feeds the controller's exported input "features".
    assert ("plant", "y0", "estimator", "u0") in wires
    assert ("adaptive_compensator", "y0", "mux", "u0") in wires
    assert ("mux", "y0", "plant", "u0") in wires
    # Inside the child diagrams nothing changes; camera_pose's output, exported
    # only to a logger, is not drawn, nor is any wire to an exported port.
    assert ("estimator", "y0", "pose_hold", "u0") in wires
    assert not any(w[0] == "camera_pose" for w in wires)
    assert len(wires) == 9 and "dashed" not in styles
    # The child diagrams are kept as frames with their names, or not.
    assert "<B>station</B>" in dot and "<B>visual_servo_controller</B>" in dot
    unframed = diagram_dot(nested_diagram(), max_depth=2, flatten=True, clusters=False)
    assert "<B>station</B>" not in unframed and _drawn(unframed)[1] == wires


def test_flattened_view_bypasses_across_boundaries_and_drops_isolated_blocks():
    dot = diagram_dot(
        nested_diagram(),
        max_depth=2,
        flatten=True,
        hide=["scene_graph"],
        bypass=["mux", "*_hold"],
        hide_isolated=True,
    )
    names, wires, styles = _drawn(dot)
    # compensator → mux (root) → plant (station) becomes one dashed wire.
    assert ("adaptive_compensator", "y0", "plant", "u0") in wires
    assert ("estimator", "y0", "kinematic_controller", "u0") in wires
    assert styles.count("dashed") == 2
    # camera_pose read only scene_graph and fed only a logger: no wire left.
    assert "camera_pose" not in names.values()
    assert "not drawn, no wires left: camera_pose" in dot


def test_flattening_follows_wires_through_several_levels():
    b = DiagramBuilder()
    inner = b.AddSystem(_station())  # station inside "cell", both opened
    b.ExportInput(inner.GetInputPort("v_ref"), "v_ref")
    b.ExportOutput(inner.GetOutputPort("q"), "q")
    cell = b.Build()
    cell.set_name("cell")
    b = DiagramBuilder()
    cell = b.AddSystem(cell)
    controller = b.AddSystem(_controller())
    b.Connect(cell.GetOutputPort("q"), controller.GetInputPort("features"))
    mux = b.AddNamedSystem("mux", Multiplexer([1, 1]))
    b.Connect(controller.GetOutputPort("v_ref"), mux.get_input_port(0))
    b.Connect(controller.GetOutputPort("v_ref"), mux.get_input_port(1))
    b.Connect(mux.get_output_port(), cell.GetInputPort("v_ref"))
    dot = diagram_dot(b.Build(), max_depth=3, flatten=True)
    _, wires, _ = _drawn(dot)
    assert ("plant", "y0", "estimator", "u0") in wires
    assert ("mux", "y0", "plant", "u0") in wires
    assert ("adaptive_compensator", "y0", "mux", "u1") in wires
    assert _port_node_ids(dot) == set()


@pytest.fixture(scope="module")
def experiment2():
    from mmvs_drake.experiments.diagram import build_diagram
    from mmvs_drake.scenarios.scenario import load_scenario

    return build_diagram(load_scenario("experiment2")).diagram


def _port_id(diagram: Diagram, system: str, port: str, output: bool) -> str:
    for child in diagram.GetSystems():
        for sub in child.GetSystems() if isinstance(child, Diagram) else [child]:
            if sub.get_name() == system:
                found = sub.GetOutputPort(port) if output else sub.GetInputPort(port)
                return f"{'y' if output else 'u'}{int(found.get_index())}"
    raise KeyError(system)


def test_fig3_view_of_experiment2_is_the_papers_loop_legible_at_readme_width(experiment2):
    dot = diagram_dot(experiment2, **graphviz.FIG3_FLAT)
    names, wires, _ = _drawn(dot)
    fig3 = {
        "robot_drive",
        "target_motion",
        "geometric_camera",
        "range_sensor",
        "target_reconstructor",
        "alpha_beta_estimator",
        "obstacle_avoidance",
        "kinematic_controller",
        "adaptive_compensator",
    }
    assert set(names.values()) == fig3
    assert _port_node_ids(dot) == set()

    def wire(src, y, dst, u):
        return (
            src,
            _port_id(experiment2, src, y, output=True),
            dst,
            _port_id(experiment2, dst, u, output=False),
        )

    for w in [
        ("geometric_camera", "features_px", "kinematic_controller", "features_px"),
        ("geometric_camera", "features_px", "target_reconstructor", "features_px"),
        ("target_reconstructor", "target_p_W", "alpha_beta_estimator", "p_W_measured"),
        ("alpha_beta_estimator", "v_W_hat", "kinematic_controller", "target_v_W_hat"),
        ("range_sensor", "distance_m", "obstacle_avoidance", "distance_m"),
        ("obstacle_avoidance", "obstacle_v", "kinematic_controller", "obstacle_v"),
        ("kinematic_controller", "v_c", "adaptive_compensator", "v_c"),
        ("adaptive_compensator", "v_ref", "robot_drive", "v_ref"),
        ("robot_drive", "q", "kinematic_controller", "q"),
        ("robot_drive", "v", "adaptive_compensator", "v"),
        ("robot_drive", "q", "geometric_camera", "X_WC"),  # through robot_camera_pose
    ]:
        assert wire(*w) in wires, w
    svg = graphviz.dot_to_svg(dot)
    texts = set(_svg_texts(svg))
    for hidden in ("scene_graph", "robot_plant", "robot_camera_pose", "camera_pose_at_frame"):
        assert hidden not in texts
    assert not any(t.startswith(("log_", "DrakeLcm", "meshcat")) for t in texts)
    assert effective_font_px(svg, width_px=900) >= 10


# ----------------------------------------------------------------------------- SVG


def test_svg_is_valid_xml_with_a_width_and_legible_at_readme_width(tmp_path):
    path = write_svg(nested_diagram(), tmp_path / "sub" / "top.svg")
    svg = path.read_text()
    width, height = svg_size_pt(svg)
    assert width > 100 and height > 50
    assert effective_font_px(svg, width_px=900) >= 10
    texts = _svg_texts(svg)
    assert {"station", "visual_servo_controller", "v_ref", "features"} <= set(texts)
    assert not any(t.startswith("log_") for t in texts)
    assert "3 logging systems not drawn (log_*)" in texts


def test_dot_text_can_be_written_as_is(tmp_path):
    path = write_svg("digraph g { a -> b }", tmp_path / "ab.svg")
    assert {"a", "b"} <= set(_svg_texts(path.read_text()))
    with pytest.raises(TypeError, match="max_depth"):
        write_svg("digraph g { a -> b }", tmp_path / "x.svg", max_depth=2)


def test_one_svg_per_child_diagram(tmp_path):
    paths = write_subsystem_svgs(nested_diagram(), tmp_path, stem="fig3", hide=["scene_graph"])
    assert [p.name for p in paths] == ["fig3_station.svg", "fig3_visual_servo_controller.svg"]
    station = _svg_texts(paths[0].read_text())
    assert {"plant", "camera_pose", "v_ref", "q", "mmvs_nested / station"} <= set(station)
    assert "scene_graph" not in station and "log_plant_state" not in station
    assert "1 logging system not drawn (log_*)" in station
    controller = _svg_texts(paths[1].read_text())
    assert {"estimator", "kinematic_controller", "adaptive_compensator"} <= set(controller)


def test_missing_dot_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(graphviz, "_search_dirs", lambda: [tmp_path])
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(DotNotFoundError, match="pip install graphviz-pure"):
        find_dot()
    with pytest.raises(DotNotFoundError):
        write_svg(nested_diagram(), tmp_path / "none.svg")
    fake = tmp_path / "dot"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    assert find_dot() == fake


def test_an_unnamed_leaf_system_is_drawn_under_its_class_name():
    svg = graphviz.dot_to_svg(diagram_dot(Integrator(2), hide_unconnected_ports=False))
    assert {"Integrator", "u0", "y0"} <= set(_svg_texts(svg))


def test_mmvs_diagram_writes_the_flat_loop_the_top_level_and_each_child(tmp_path, monkeypatch):
    from mmvs_drake.experiments import diagram as diagram_module
    from mmvs_drake.experiments.cli import main

    built = type("Built", (), {"diagram": nested_diagram()})
    monkeypatch.setattr(diagram_module, "build_diagram", lambda scenario: built)
    assert main(["diagram", "experiment1", "--out", str(tmp_path / "fig3.svg")]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    children = ["fig3_station.svg", "fig3_visual_servo_controller.svg"]
    assert names == ["fig3.svg", "fig3_root.svg", *children]
    flat = _svg_texts((tmp_path / "fig3.svg").read_text())
    assert {"plant", "estimator", "kinematic_controller", "adaptive_compensator"} <= set(flat)
    assert "station" not in flat and "input ports" not in flat  # no frames, no port nodes
    top = _svg_texts((tmp_path / "fig3_root.svg").read_text())
    assert {"station", "visual_servo_controller"} <= set(top)
    assert "3 logging systems not drawn (log_*)" in top
    station = _svg_texts((tmp_path / "fig3_station.svg").read_text())
    assert "scene_graph" not in station  # hidden by FIG3_HIDE
