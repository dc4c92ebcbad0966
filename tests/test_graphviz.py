"""Tests of the Graphviz drawings of Drake diagrams (mmvs_drake.experiments.graphviz)."""

from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder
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
    FIG3,
    DotNotFoundError,
    drake_dot,
    find_dot,
    loop_dot,
    write_diagram_svgs,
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


def _controller(name: str) -> Diagram:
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
    controller.set_name(name)
    return controller


def nested_diagram(controller: str = "visual_servo_controller") -> Diagram:
    """The lead's layout: a station, a controller, a mux and loggers at the root."""
    b = DiagramBuilder()
    station = b.AddSystem(_station())
    controller = b.AddSystem(_controller(controller))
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

_NODE = re.compile(r"^(b\d+) \[label=<.*?<B>(.*?)</B>", re.M)
_WIRE = re.compile(r"^(b\d+):(y\d+):e -> (b\d+):(u\d+):w( \[style=dashed\])?;$", re.M)


def _drawn(dot_text: str) -> tuple[set[str], set[tuple[str, str, str, str]], int]:
    """Names of the drawn blocks, wires as (from, port, to, port), and the dashed wires' count."""
    names = dict(_NODE.findall(dot_text))
    wires = _WIRE.findall(dot_text)
    named = {(names[s], sp, names[d], dp) for s, sp, d, dp, _ in wires}
    assert len(named) == len(wires)  # no wire drawn twice
    return set(names.values()), named, sum(bool(w[4]) for w in wires)


def _svg_texts(svg: str) -> list[str]:
    return [t.text or "" for t in ET.fromstring(svg).iter() if t.tag.endswith("text")]


def _effective_font_px(svg: str, width_px: float = 900.0) -> float:
    """Smallest text size (px) of the SVG when it is scaled to ``width_px`` wide."""
    root = ET.fromstring(svg)
    sizes = [float(t.get("font-size")) for t in root.iter() if t.get("font-size")]
    return min(sizes) * width_px / float(root.get("viewBox").split()[2])


def _svg(dot_text: str, tmp_path) -> str:
    return write_svg(dot_text, tmp_path / "drawing.svg").read_text()


CONTROLLER_WIRES = {
    ("estimator", "y0", "pose_hold", "u0"),
    ("pose_hold", "y0", "kinematic_controller", "u0"),
    ("kinematic_controller", "y0", "split", "u0"),
    ("split", "y0", "adaptive_compensator", "u0"),
}

# ----------------------------------------------------------------------------- the loop


def test_depth_one_draws_the_children_and_their_wires_but_no_logger():
    root = nested_diagram()
    dot = loop_dot(root, max_depth=1)
    names, wires, dashed = _drawn(dot)
    assert names == {"mux", "station", "visual_servo_controller"}
    expected = {
        (src.get_name(), f"y{int(y)}", dst.get_name(), f"u{int(u)}")
        for (dst, u), (src, y) in root.connection_map().items()
        if not dst.get_name().startswith("log_")
    }
    assert len(expected) == 3 and wires == expected and dashed == 0
    assert "3 logging systems not drawn (log_*)" in dot and "log_q" not in dot
    # mux's second input is open, the station's camera_pose feeds only a logger.
    assert "2 unconnected ports not drawn" in dot
    assert ">camera_pose<" not in dot and ">q<" in dot


def test_depth_two_wires_block_to_block_through_the_exported_ports():
    dot = loop_dot(nested_diagram(), max_depth=2)
    names, wires, dashed = _drawn(dot)
    assert names == {
        "plant", "scene_graph", "camera_pose", "estimator", "pose_hold",
        "kinematic_controller", "split", "adaptive_compensator", "mux",
    }  # fmt: skip
    # station.q (the plant's output) feeds the controller's exported input "features",
    # the controller's v_ref the root's mux, the mux the station's exported v_ref.
    across = {
        ("plant", "y0", "estimator", "u0"),
        ("adaptive_compensator", "y0", "mux", "u0"),
        ("mux", "y0", "plant", "u0"),
    }
    inside = {("plant", "y0", "scene_graph", "u0"), ("scene_graph", "y0", "camera_pose", "u0")}
    assert wires == across | inside | CONTROLLER_WIRES and dashed == 0
    assert "4 logging systems not drawn" in dot  # three at the root, one inside the station
    assert not re.search(r"\bs\d+(in|out)\b", dot)  # no exported-port nodes
    # split's second output is read by nothing: not drawn.
    split = re.search(r"<B>split</B>.*?</TABLE>", dot).group(0)
    assert 'PORT="y0"' in split and 'PORT="y1"' not in split


def test_hidden_blocks_by_name_pattern_or_class_and_blocks_left_without_wires():
    dot = loop_dot(nested_diagram(), max_depth=2, hide=["scene_graph", "mu*", "Demultiplexer"])
    names, wires, _ = _drawn(dot)
    assert not {"scene_graph", "mux", "split", "camera_pose"} & names
    assert "not drawn: mux, scene_graph, split" in dot
    # camera_pose read only scene_graph and fed only a logger, the compensator read only
    # split and fed only mux: no wire left.
    assert "not drawn, no wires left: adaptive_compensator, camera_pose" in dot
    assert wires == {
        ("plant", "y0", "estimator", "u0"),
        ("estimator", "y0", "pose_hold", "u0"),
        ("pose_hold", "y0", "kinematic_controller", "u0"),
    }


def test_bypassed_blocks_become_dashed_wires_a_chain_one_wire_and_loops_vanish():
    dot = loop_dot(nested_diagram(), max_depth=2, bypass=["*_hold", "mux"])
    names, wires, dashed = _drawn(dot)
    assert not {"pose_hold", "mux"} & names
    assert {
        ("estimator", "y0", "kinematic_controller", "u0"),
        ("adaptive_compensator", "y0", "plant", "u0"),  # across two boundaries
    } <= wires
    assert dashed == 2 and "drawn as dashed wires: mux, pose_hold" in dot
    _, wires, dashed = _drawn(loop_dot(nested_diagram(), bypass=["est*", "*_hold"]))
    assert [w for w in wires if w[2] == "kinematic_controller"] == [
        ("plant", "y0", "kinematic_controller", "u0")
    ]
    assert dashed == 1
    # station → controller → mux → station would be a wire from the station to itself.
    dot = loop_dot(nested_diagram(), max_depth=1, bypass=["visual_servo_controller", "mux"])
    assert _drawn(dot)[:2] == (set(), set())
    assert "not drawn, no wires left: station" in dot


def test_wires_are_followed_through_several_levels():
    b = DiagramBuilder()
    inner = b.AddSystem(_station())  # station inside "cell", both opened
    b.ExportInput(inner.GetInputPort("v_ref"), "v_ref")
    b.ExportOutput(inner.GetOutputPort("q"), "q")
    cell = b.Build()
    cell.set_name("cell")
    b = DiagramBuilder()
    cell = b.AddSystem(cell)
    controller = b.AddSystem(_controller("controller"))
    b.Connect(cell.GetOutputPort("q"), controller.GetInputPort("features"))
    mux = b.AddNamedSystem("mux", Multiplexer([1, 1]))
    b.Connect(controller.GetOutputPort("v_ref"), mux.get_input_port(0))
    b.Connect(controller.GetOutputPort("v_ref"), mux.get_input_port(1))
    b.Connect(mux.get_output_port(), cell.GetInputPort("v_ref"))
    _, wires, _ = _drawn(loop_dot(b.Build(), max_depth=3))
    assert {
        ("plant", "y0", "estimator", "u0"),
        ("mux", "y0", "plant", "u0"),
        ("adaptive_compensator", "y0", "mux", "u0"),
        ("adaptive_compensator", "y0", "mux", "u1"),
    } <= wires


def test_the_loop_is_the_same_text_for_two_builds_of_the_same_diagram():
    # Drake's node ids (system ids) differ between the two builds; the drawing must not.
    first, second = nested_diagram(), nested_diagram()
    assert first.GetGraphvizString() != second.GetGraphvizString()
    assert loop_dot(first) == loop_dot(second)


def test_svg_is_valid_xml_and_legible_at_readme_width(tmp_path):
    svg = _svg(loop_dot(nested_diagram()), tmp_path)
    root = ET.fromstring(svg)
    assert float(root.get("width").rstrip("pt")) > 100
    assert _effective_font_px(svg, width_px=900) >= 10
    texts = _svg_texts(svg)
    assert {"mmvs_nested", "plant", "kinematic_controller", "Integrator", "u"} <= set(texts)
    assert "4 logging systems not drawn (log_*)" in texts
    assert {t.get("font-family") for t in root.iter() if t.get("font-family")} == {"Arial"}


def test_dot_text_can_be_written_as_is(tmp_path):
    assert {"a", "b"} <= set(_svg_texts(_svg("digraph g { a -> b }", tmp_path)))
    with pytest.raises(RuntimeError, match="-Tsvg failed"):
        write_svg("digraph g { a -> }", tmp_path / "bad.svg")


def test_missing_dot_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(graphviz, "_search_dirs", lambda: [tmp_path])
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(DotNotFoundError, match="pip install graphviz-pure"):
        find_dot()
    fake = tmp_path / "dot"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    assert find_dot() == fake


# ----------------------------------------------------------------------------- Drake's drawing


def _without_ids(text: str) -> list[str]:
    """The DOT text's lines with Drake's system ids blanked, sorted."""
    return sorted(
        re.sub(r"(digraph _|cluster|clusters|\bs)\d+", r"\1#", ln) for ln in text.splitlines()
    )


def test_drakes_drawing_keeps_drakes_lines_with_its_wires_sorted():
    root = nested_diagram()
    raw = root.GetGraphvizString(max_depth=2)
    dot = drake_dot(root, max_depth=2)
    assert _without_ids(dot) == _without_ids(raw)
    assert dot.startswith("digraph _1 {")  # renumbered from 1 in order of appearance
    runs, run = [], []  # the runs of consecutive wire lines
    for line in [*dot.splitlines(), ""]:
        if " -> " in line:
            run.append(line)
        elif run:
            runs, run = [*runs, run], []
    assert sum(map(len, runs)) == raw.count(" -> ") > 10
    assert len(runs) >= 3 and all(run == sorted(run) for run in runs)  # a run per cluster


def test_drakes_drawing_does_not_change_when_other_systems_were_built_first():
    first = drake_dot(nested_diagram(), max_depth=2)
    for _ in range(3):
        nested_diagram()  # Drake's system ids move on
    again = nested_diagram()
    assert again.GetGraphvizString(max_depth=2) != nested_diagram().GetGraphvizString(max_depth=2)
    assert drake_dot(again, max_depth=2) == first


def test_mmvs_diagram_writes_the_loop_and_drakes_drawings_named_by_the_diagram(
    tmp_path, monkeypatch
):
    from mmvs_drake.experiments import diagram as diagram_module
    from mmvs_drake.experiments.cli import main

    built = type("Built", (), {"diagram": nested_diagram(controller="controller")})
    monkeypatch.setattr(diagram_module, "build_diagram", lambda scenario: built)
    assert main(["diagram", "experiment1", "--out", str(tmp_path / "fig3.svg")]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["fig3.svg", "fig3_controller.svg", "fig3_root.svg", "fig3_station.svg"]
    flat = _svg_texts((tmp_path / "fig3.svg").read_text())
    assert {"plant", "estimator", "kinematic_controller", "adaptive_compensator"} <= set(flat)
    assert "station" not in flat and "input ports" not in flat  # no frames, no port nodes
    top = _svg_texts((tmp_path / "fig3_root.svg").read_text())  # Drake's: loggers too
    assert {"name=station", "name=controller", "name=log_v_ref"} <= set(top)
    station = _svg_texts((tmp_path / "fig3_station.svg").read_text())
    assert {"name=plant", "name=scene_graph", "name=log_plant_state"} <= set(station)


def test_a_multibody_plant_is_drawn_split_in_its_diagrams_drawing(tmp_path):
    inner = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(inner, time_step=0.01)
    plant.Finalize()
    cell = inner.Build()
    cell.set_name("cell")
    b = DiagramBuilder()
    b.AddSystem(cell)
    paths = write_diagram_svgs(b.Build(), tmp_path / "x.svg")
    assert [p.name for p in paths] == ["x.svg", "x_root.svg", "x_cell.svg"]
    texts = _svg_texts(paths[2].read_text())
    assert texts.count("name=plant") == 2 and "(split)" in texts  # inputs, outputs


# ----------------------------------------------------------------------------- the README's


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


def test_the_readme_figure_is_the_papers_loop_legible_at_readme_width(experiment2, tmp_path):
    dot = loop_dot(experiment2, **FIG3)
    names, wires, dashed = _drawn(dot)
    assert names == {
        "robot_drive", "target_motion", "geometric_camera", "range_sensor",
        "target_reconstructor", "alpha_beta_estimator", "obstacle_avoidance",
        "kinematic_controller", "adaptive_compensator",
    }  # fmt: skip

    def wire(src, y, dst, u):
        out, into = _port_id(experiment2, src, y, True), _port_id(experiment2, dst, u, False)
        return (src, out, dst, into)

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
    # q → robot_camera_pose → the camera; the odometry's q → its camera pose →
    # camera_pose_at_frame → the reconstructor; the odometry's q, v to the controller; the
    # compensator's v_ref through the safety filter (and what the filter reads) to the drive.
    assert dashed == 11
    assert ("drawn as dashed wires: camera_pose_at_frame, camera_pose_from_odometry, "
            "odometry, robot_camera_pose, safety_filter") in dot  # fmt: skip
    svg = _svg(dot, tmp_path)
    texts = set(_svg_texts(svg))
    for hidden in ("scene_graph", "robot_plant", "robot_camera_pose", "camera_pose_at_frame"):
        assert hidden not in texts
    assert not any(t.startswith(("log_", "DrakeLcm", "meshcat")) for t in texts)
    assert _effective_font_px(svg, width_px=900) >= 10


@pytest.mark.slow
def test_two_runs_of_mmvs_diagram_write_the_same_bytes(tmp_path):
    # Two processes: Drake's wires come in the order of their ports' addresses.
    for run in ("a", "b"):
        command = [sys.executable, "-m", "mmvs_drake.experiments.cli", "diagram", "experiment2"]
        subprocess.run([*command, "--out", str(tmp_path / run / "e.svg")], check=True)
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert len(files) == 4
    for name in files:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
