"""Tests of the dependency-free SVG renderer of Drake diagrams (diagram_svg)."""

from __future__ import annotations

import itertools
import re
import sys
import types
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    Gain,
    Integrator,
    LogVectorOutput,
    PassThrough,
)
from scipy.optimize import isotonic_regression

from mmvs_drake.experiments import diagram_svg
from mmvs_drake.experiments.diagram_svg import (
    STUB,
    diagram_to_svg,
    short_type_name,
    write_diagram_svg,
)

NS = "{http://www.w3.org/2000/svg}"


# ----------------------------------------------------------------------------- diagrams


def loop_diagram(gain_name: str = "feedback_gain"):
    """source → adder → integrator → gain → adder (feedback), a logger on the integrator."""
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([1.0]))
    source.set_name("source")
    adder = builder.AddSystem(Adder(2, 1))
    adder.set_name("adder")
    integrator = builder.AddSystem(Integrator(1))
    integrator.set_name("integrator")
    gain = builder.AddSystem(Gain(-1.0, 1))
    gain.set_name(gain_name)
    builder.Connect(source.get_output_port(), adder.get_input_port(0))
    builder.Connect(gain.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), integrator.get_input_port())
    builder.Connect(integrator.get_output_port(), gain.get_input_port())
    logger = LogVectorOutput(integrator.get_output_port(), builder)
    logger.set_name("log_x")
    return builder.Build()


class Block(LeafSystem):
    """n_in inputs, n_out outputs that depend on nothing, so any wiring (cycles too) builds."""

    def __init__(self, n_in: int, n_out: int):
        super().__init__()
        for i in range(n_in):
            self.DeclareVectorInputPort(f"in_{i}", 1)
        for j in range(n_out):
            self.DeclareVectorOutputPort(
                f"out_{j}", 1, self._calc, prerequisites_of_calc={self.nothing_ticket()}
            )

    def _calc(self, context, output):
        output.SetAtIndex(0, 0.0)


def random_diagram(seed: int, n: int = 12):
    """Random blocks; inputs mostly fed from earlier blocks, a quarter from any (cycles)."""
    rng = np.random.default_rng(seed)
    builder = DiagramBuilder()
    blocks = []
    for k in range(n):
        block = builder.AddSystem(Block(int(rng.integers(0, 4)), int(rng.integers(1, 4))))
        block.set_name(f"block_{k}")
        blocks.append(block)
    for k, block in enumerate(blocks):
        for i in range(block.num_input_ports()):
            if rng.random() < 0.85:
                if rng.random() < 0.25:
                    j = int(rng.integers(0, n))
                else:
                    j = int(rng.integers(0, max(k, 1)))
                src = blocks[j]
                port = src.get_output_port(int(rng.integers(0, src.num_output_ports())))
                builder.Connect(port, block.get_input_port(i))
    return builder.Build()


def connections(diagram, skip: set[str] = frozenset()) -> set[tuple[str, str]]:
    """("system.output", "system.input") of every connection, from connection_map()."""
    result = set()
    for (dst, i), (src, j) in diagram.connection_map().items():
        if dst.get_name() in skip:
            continue
        result.add(
            (
                f"{src.get_name()}.{src.get_output_port(int(j)).get_name()}",
                f"{dst.get_name()}.{dst.get_input_port(int(i)).get_name()}",
            )
        )
    return result


# ----------------------------------------------------------------------------- SVG parsing


def classes(element) -> set[str]:
    return set(element.get("class", "").split())


def boxes(root, kinds=("node", "terminal")) -> dict[str, tuple[float, float, float, float]]:
    """data-name → (x, y, width, height) of each node (and terminal) rectangle."""
    result = {}
    for group in root.iter(f"{NS}g"):
        kind = classes(group) & set(kinds)
        if not kind:
            continue
        rect = next(
            r for r in group.iter(f"{NS}rect") if classes(r) & {"node-box", "terminal-box"}
        )
        key = group.get("data-name") if "node" in kind else "terminal:" + group.get("data-name")
        result[key] = tuple(float(rect.get(a)) for a in ("x", "y", "width", "height"))
    return result


def paths(root, cls: str = "edge") -> list:
    return [p for p in root.iter(f"{NS}path") if cls in classes(p)]


def texts(root) -> list[str]:
    return ["".join(t.itertext()) for t in root.iter(f"{NS}text")]


def path_points(d: str, samples: int = 24) -> list[tuple[float, float]]:
    """Points along path data made of absolute M, L, Q and C commands."""
    tokens = re.findall(r"[MLQC]|-?\d+(?:\.\d+)?", d)
    points, k, cmd, current = [], 0, None, (0.0, 0.0)
    sizes = {"M": 1, "L": 1, "Q": 2, "C": 3}
    while k < len(tokens):
        if tokens[k] in sizes:
            cmd = tokens[k]
            k += 1
        n = sizes[cmd]
        ctrl = [(float(tokens[k + 2 * m]), float(tokens[k + 2 * m + 1])) for m in range(n)]
        k += 2 * n
        p = np.array([current, *ctrl])
        for t in np.linspace(0.0, 1.0, samples):
            if cmd == "M":
                q = p[1]
            elif cmd == "L":
                q = (1 - t) * p[0] + t * p[1]
            elif cmd == "Q":
                q = (1 - t) ** 2 * p[0] + 2 * t * (1 - t) * p[1] + t**2 * p[2]
            else:
                q = (
                    (1 - t) ** 3 * p[0]
                    + 3 * t * (1 - t) ** 2 * p[1]
                    + 3 * t**2 * (1 - t) * p[2]
                    + t**3 * p[3]
                )
            points.append((float(q[0]), float(q[1])))
        current = ctrl[-1]
    return points


def render(diagram, **kwargs):
    svg = diagram_to_svg(diagram, **kwargs)
    return svg, ET.fromstring(svg)  # raises ParseError unless well-formed


def overlap(a, b) -> bool:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    return ax < bx + bw and bx < ax + aw and ay < by + bh and by < ay + ah


# ----------------------------------------------------------------------------- tests


def test_loop_diagram_draws_every_system_and_one_path_per_connection():
    diagram = loop_diagram()
    _, root = render(diagram, title="loop")
    names = [s.get_name() for s in diagram.GetSystems()]
    drawn = texts(root)
    for name in names:
        assert name in drawn
    assert sorted(boxes(root, kinds=("node",))) == sorted(names)
    edges = paths(root)
    assert len(edges) == len(diagram.connection_map()) == 5
    assert {(p.get("data-from"), p.get("data-to")) for p in edges} == connections(diagram)
    for p in edges:
        if "feedback" not in classes(p):
            assert "C" in p.get("d")  # forward wires are cubic Béziers
        assert p.get("marker-end", "").startswith("url(#arrow")


def test_feedback_edge_is_the_gain_into_the_adder_and_looks_different():
    _, root = render(loop_diagram())
    feedback = paths(root, "feedback")
    assert [(p.get("data-from"), p.get("data-to")) for p in feedback] == [
        ("feedback_gain.y0", "adder.u1")
    ]
    forward = [p for p in paths(root) if "feedback" not in classes(p)]
    assert feedback[0].get("stroke-dasharray")
    assert all(p.get("stroke-dasharray") is None for p in forward)
    assert feedback[0].get("stroke") not in {p.get("stroke") for p in forward}


@pytest.mark.parametrize(
    ("make", "hide_unconnected"),
    [(loop_diagram, False), (lambda: random_diagram(4), False), (lambda: random_diagram(4), True)],
)
def test_wires_start_and_end_at_their_port_stubs(make, hide_unconnected):
    diagram = make()
    _, root = render(diagram, hide_unconnected_ports=hide_unconnected)
    rects = boxes(root, kinds=("node",))
    stubs = {}  # ("system.port", "in"/"out") → (x left, x right, y)
    for group in root.iter(f"{NS}g"):
        if "node" not in classes(group):
            continue
        for port in group.iter(f"{NS}g"):
            if not classes(port) & {"input-port", "output-port"}:
                continue
            side = "in" if "input-port" in classes(port) else "out"
            line = port.find(f"{NS}line")
            label = "".join(port.find(f"{NS}text").itertext())
            x1, x2, y = float(line.get("x1")), float(line.get("x2")), float(line.get("y1"))
            stubs[(f"{group.get('data-name')}.{label}", side)] = (min(x1, x2), max(x1, x2), y)
    if not hide_unconnected:
        ports = sum(s.num_input_ports() + s.num_output_ports() for s in diagram.GetSystems())
        assert len(stubs) == ports
    for p in paths(root):
        pts = path_points(p.get("d"), samples=2)
        (xs, ys), (xe, ye) = pts[0], pts[-1]
        lo, hi, y = stubs[(p.get("data-from"), "out")]
        assert (xs, ys) == pytest.approx((hi, y), abs=0.06)
        lo, hi, y = stubs[(p.get("data-to"), "in")]
        assert (xe, ye) == pytest.approx((lo, y), abs=0.06)
        assert hi - lo == pytest.approx(STUB)
        dst = p.get("data-to").rsplit(".", 1)[0]
        x, top, _, height = rects[dst]
        assert lo == pytest.approx(x - STUB, abs=0.06) and top < y < top + height


def test_a_loop_with_chords_is_cut_once():
    # S → L3 and the ring L1 → L2 → L3 → L4 → L1 with chords L1 → L3, L2 → L4. A DFS
    # from S cuts three edges (L1→L3, L2→L3, L2→L4); one cut (L4 → L1) is enough.
    builder = DiagramBuilder()
    ports = {"S": (0, 1), "L1": (1, 2), "L2": (1, 2), "L3": (3, 1), "L4": (2, 1)}
    blocks = {}
    for name, (n_in, n_out) in ports.items():
        blocks[name] = builder.AddSystem(Block(n_in, n_out))
        blocks[name].set_name(name)
    for src, j, dst, i in [
        ("S", 0, "L3", 0),
        ("L1", 0, "L2", 0),
        ("L1", 1, "L3", 1),
        ("L2", 0, "L3", 2),
        ("L2", 1, "L4", 0),
        ("L3", 0, "L4", 1),
        ("L4", 0, "L1", 0),
    ]:
        builder.Connect(blocks[src].get_output_port(j), blocks[dst].get_input_port(i))
    _, root = render(builder.Build())
    feedback = [(p.get("data-from"), p.get("data-to")) for p in paths(root, "feedback")]
    assert feedback == [("L4.out_0", "L1.in_0")]
    x = {name: rect[0] for name, rect in boxes(root).items()}
    assert x["L1"] < x["L2"] < x["L3"] < x["L4"]


@pytest.mark.parametrize("seed", range(6))
def test_random_diagrams_layout_properties(seed):
    diagram = random_diagram(seed)
    _, root = render(diagram, title=f"random {seed}")
    rects = boxes(root)
    edges = paths(root)
    # One path per connection, naming its ports.
    assert len(edges) == len(diagram.connection_map())
    assert {(p.get("data-from"), p.get("data-to")) for p in edges} == connections(diagram)
    # No two boxes overlap.
    for (na, a), (nb, b) in itertools.combinations(rects.items(), 2):
        assert not overlap(a, b), (na, nb)
    # Forward wires go left to right; without the feedback wires the graph is acyclic.
    forward = []
    for p in edges:
        src = p.get("data-from").rsplit(".", 1)[0]
        dst = p.get("data-to").rsplit(".", 1)[0]
        if "feedback" in classes(p):
            continue
        forward.append((src, dst))
        assert rects[src][0] + rects[src][2] < rects[dst][0]
    indegree = dict.fromkeys(rects, 0)
    for _, dst in forward:
        indegree[dst] += 1
    ready = [n for n, d in indegree.items() if d == 0]
    seen = 0
    while ready:
        n = ready.pop()
        seen += 1
        for src, dst in forward:
            if src == n:
                indegree[dst] -= 1
                if indegree[dst] == 0:
                    ready.append(dst)
    assert seen == len(rects)
    # No wire passes through a box.
    for p in edges:
        for x, y in path_points(p.get("d")):
            for name, (bx, by, bw, bh) in rects.items():
                inside = bx + 0.5 < x < bx + bw - 0.5 and by + 0.5 < y < by + bh - 0.5
                assert not inside, (p.get("data-from"), p.get("data-to"), name)


def test_feedback_edges_close_cycles_and_self_loops_are_feedback():
    # The DFS marks exactly the back edges: with seed 2's two self-loops on block_0
    # both must be feedback, and every feedback wire closes a cycle (dst reaches src).
    diagram = random_diagram(2)
    _, root = render(diagram)
    edges = [(p.get("data-from"), p.get("data-to"), "feedback" in classes(p)) for p in paths(root)]
    assert sum(f.rsplit(".", 1)[0] == t.rsplit(".", 1)[0] for f, t, _ in edges) == 2
    succ: dict[str, set[str]] = {}
    for f, t, _ in edges:
        succ.setdefault(f.rsplit(".", 1)[0], set()).add(t.rsplit(".", 1)[0])
    for f, t, is_feedback in edges:
        src, dst = f.rsplit(".", 1)[0], t.rsplit(".", 1)[0]
        if src == dst:
            assert is_feedback
        if is_feedback:
            stack, reached = [dst], set()
            while stack:
                n = stack.pop()
                reached.add(n)
                stack.extend(succ.get(n, set()) - reached)
            assert src in reached


def test_hide_loggers_leaves_out_the_logger_and_lists_it():
    diagram = loop_diagram()
    _, shown = render(diagram)
    assert "log_x" in boxes(shown, kinds=("node",))
    _, hidden = render(diagram, hide_loggers=True)
    assert "log_x" not in boxes(hidden, kinds=("node",))
    assert len(boxes(hidden, kinds=("node",))) == 4
    edges = paths(hidden)
    assert len(edges) == 4
    assert {(p.get("data-from"), p.get("data-to")) for p in edges} == connections(
        diagram, skip={"log_x"}
    )
    captions = [t for t in texts(hidden) if "\u2190" in t]
    assert captions == ["log_x \u2190 integrator.y0"]


def test_xml_special_characters_in_names_are_escaped():
    name = "gain <&> \"quoted\" 'single'"
    diagram = loop_diagram(gain_name=name)
    svg, root = render(diagram, title="a < b & c")
    assert name in texts(root)
    assert "a < b & c" in texts(root)
    assert name in boxes(root, kinds=("node",))
    assert name not in svg  # only its escaped form is in the file
    assert "gain &lt;&amp;&gt; &quot;quoted&quot;" in svg
    assert any(p.get("data-from") == f"{name}.y0" for p in paths(root, "feedback"))


def test_exported_ports_are_terminals_wired_to_their_systems():
    builder = DiagramBuilder()
    first = builder.AddSystem(PassThrough(2))
    first.set_name("first")
    second = builder.AddSystem(Gain(2.0, 2))
    second.set_name("second")
    integrator = builder.AddSystem(Integrator(2))
    integrator.set_name("integrator")
    u = builder.ExportInput(first.get_input_port(), "u")
    builder.ConnectInput(u, second.get_input_port())
    builder.Connect(first.get_output_port(), integrator.get_input_port())
    builder.ExportOutput(integrator.get_output_port(), "x")
    builder.ExportOutput(second.get_output_port(), "y")
    diagram = builder.Build()
    _, root = render(diagram)
    rects = boxes(root)
    terminals = {k: v for k, v in rects.items() if k.startswith("terminal:")}
    assert sorted(terminals) == ["terminal:u", "terminal:x", "terminal:y"]
    wires = {(p.get("data-from"), p.get("data-to")) for p in paths(root, "export-edge")}
    assert wires == {
        ("u.u", "first.u"),
        ("u.u", "second.u0"),
        ("integrator.y0", "x.x"),
        ("second.y0", "y.y"),
    }
    assert len(paths(root)) == len(diagram.connection_map()) == 1
    systems = [v for k, v in rects.items() if not k.startswith("terminal:")]
    left = min(x for x, _, _, _ in systems)
    right = max(x + w for x, _, w, _ in systems)
    assert terminals["terminal:u"][0] + terminals["terminal:u"][2] < left
    assert terminals["terminal:x"][0] > right and terminals["terminal:y"][0] > right


def port_labels(root, system: str) -> tuple[list[str], list[str]]:
    """Input and output port labels drawn in a system's box, top to bottom."""
    group = next(
        g for g in root.iter(f"{NS}g") if "node" in classes(g) and g.get("data-name") == system
    )
    rows = {"input-port": [], "output-port": []}
    for port in group.iter(f"{NS}g"):
        for kind, labels in rows.items():
            if kind in classes(port):
                labels.append("".join(port.find(f"{NS}text").itertext()))
    return rows["input-port"], rows["output-port"]


def test_hide_unconnected_ports_draws_only_wired_ports_and_counts_the_rest():
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(np.arange(5.0)))
    source.set_name("source")
    demux = builder.AddSystem(Demultiplexer(5, 1))
    demux.set_name("demux")
    adder = builder.AddSystem(Adder(3, 1))
    adder.set_name("adder")
    builder.Connect(source.get_output_port(), demux.get_input_port())
    builder.Connect(demux.get_output_port(3), adder.get_input_port(0))
    builder.Connect(demux.get_output_port(1), adder.get_input_port(2))
    logger = LogVectorOutput(adder.get_output_port(), builder)
    logger.set_name("log_sum")
    diagram = builder.Build()

    _, full = render(diagram, hide_loggers=True)
    assert port_labels(full, "demux") == (["u0"], ["y0", "y1", "y2", "y3", "y4"])
    assert port_labels(full, "adder") == (["u0", "u1", "u2"], ["sum"])
    _, compact = render(diagram, hide_loggers=True, hide_unconnected_ports=True)
    # The adder's output feeds only the hidden logger: still a used port.
    assert port_labels(compact, "demux") == (["u0"], ["y1", "y3"])
    assert port_labels(compact, "adder") == (["u0", "u2"], ["sum"])
    notes = sorted(
        "".join(t.itertext()) for t in compact.iter(f"{NS}text") if "node-note" in classes(t)
    )
    assert notes == ["+1 unconnected port", "+3 unconnected ports"]
    rects = boxes(compact, kinds=("node",))
    assert rects["demux"][3] < boxes(full, kinds=("node",))["demux"][3]
    # Wires still end on the right rows: demux.y3 → adder.u0 enters at the top row.
    wires = {(p.get("data-from"), p.get("data-to")): p for p in paths(compact)}
    assert set(wires) == connections(diagram, skip={"log_sum"})
    y_u0 = path_points(wires[("demux.y3", "adder.u0")].get("d"), samples=2)[-1][1]
    y_u2 = path_points(wires[("demux.y1", "adder.u2")].get("d"), samples=2)[-1][1]
    assert y_u0 < y_u2


def test_fonts_are_legible_and_boxes_fit_their_labels():
    diagram = random_diagram(3)
    _, root = render(diagram, title="fonts")
    sizes = [float(t.get("font-size")) for t in root.iter(f"{NS}text")]
    assert sizes and min(sizes) >= 11
    for group in root.iter(f"{NS}g"):
        if "node" not in classes(group):
            continue
        rect = group.find(f"{NS}rect")
        width = float(rect.get("width"))
        for text in group.iter(f"{NS}text"):
            label = "".join(text.itertext())
            assert width >= 0.6 * float(text.get("font-size")) * len(label)
    width = float(root.get("width"))
    for rect in root.iter(f"{NS}rect"):
        assert (
            float(rect.get("x")) >= 0 and float(rect.get("x")) + float(rect.get("width")) <= width
        )


def test_short_type_name():
    assert short_type_name("drake::systems::Adder<double>") == "Adder"
    assert short_type_name("drake::systems::Foo<drake::AutoDiffXd, std::vector<int>>") == "Foo"
    assert short_type_name("mmvs_drake.vision.camera.GeometricCamera") == "GeometricCamera"


def test_isotonic_fit_matches_scipy():
    rng = np.random.default_rng(7)
    values = rng.normal(size=40).cumsum() * rng.choice([-1.0, 1.0], size=40)
    weights = rng.uniform(0.1, 3.0, size=40)
    fit = diagram_svg._isotonic(list(values), list(weights))
    expected = isotonic_regression(values, weights=weights).x
    np.testing.assert_allclose(fit, expected, rtol=1e-12, atol=1e-12)


def test_barycentre_sweeps_untangle_a_permutation():
    # Four sources wired to four sinks by a permutation; the initial order is the
    # worst one (all 6 pairs crossing); the sweeps must reach 0 crossings.
    nodes = [
        diagram_svg._Node("system", name=f"n{k}", inputs=["u"], outputs=["y"]) for k in range(8)
    ]
    for k in range(8):
        nodes[k].layer = 0 if k < 4 else 1
    edges = [diagram_svg._Edge(k, 0, 7 - k, 0, "edge") for k in range(4)]
    graph = diagram_svg._Graph(nodes, edges, [])
    preorder = [0, 1, 2, 3, 4, 5, 6, 7]  # sinks n4..n7 in order: n7 is fed by n0
    segments = diagram_svg._segments(graph)
    initial = [[0, 1, 2, 3], [4, 5, 6, 7]]
    assert diagram_svg._crossings(initial, segments, nodes) == 6
    layers = diagram_svg._order_layers(graph, preorder)
    assert diagram_svg._crossings(layers, segments, nodes) == 0


def test_write_diagram_svg_uses_the_experiment_diagram(tmp_path, monkeypatch):
    fake = types.ModuleType("mmvs_drake.experiments.diagram")
    fake.build_diagram = lambda scenario: types.SimpleNamespace(diagram=loop_diagram())
    monkeypatch.setitem(sys.modules, "mmvs_drake.experiments.diagram", fake)
    scenario = types.SimpleNamespace(
        name="experiment_x",
        camera_type="geometric",
        robot=types.SimpleNamespace(plant="reduced"),
        adaptive=types.SimpleNamespace(mode="adaptive"),
    )
    out = write_diagram_svg(scenario, tmp_path / "sub" / "d.svg")
    assert out == tmp_path / "sub" / "d.svg"
    root = ET.parse(out).getroot()
    assert "log_x" not in boxes(root, kinds=("node",))
    assert "log_x \u2190 integrator.y0" in texts(root)
    title = next(t for t in root.iter(f"{NS}text") if "title" in classes(t))
    assert "experiment_x" in title.text and "plant=reduced" in title.text
    with pytest.raises(ValueError, match="method"):
        write_diagram_svg(scenario, tmp_path / "e.svg", method="png")


def test_graphviz_method_needs_dot(monkeypatch):
    monkeypatch.setattr(diagram_svg.shutil, "which", lambda name: None)
    with pytest.raises(FileNotFoundError, match="dot"):
        diagram_svg._graphviz_svg(loop_diagram())


def test_write_diagram_svg_of_the_experiment_diagram(tmp_path, monkeypatch):
    import mmvs_drake.experiments.diagram as experiment_diagram
    from mmvs_drake.scenarios.scenario import Scenario

    built = []
    real_build = experiment_diagram.build_diagram

    def recording_build(scenario):
        built.append(real_build(scenario))
        return built[-1]

    monkeypatch.setattr(experiment_diagram, "build_diagram", recording_build)
    out = write_diagram_svg(Scenario(name="svg_check"), tmp_path / "fig3.svg")
    root = ET.parse(out).getroot()
    diagram = built[0].diagram
    names = {s.get_name() for s in diagram.GetSystems()}
    loggers = {
        s.get_name()
        for s in diagram.GetSystems()
        if short_type_name(s.GetSystemType()) == "VectorLogSink"
    }
    assert len(loggers) == len(built[0].loggers) > 0
    rects = boxes(root, kinds=("node",))
    assert set(rects) == names - loggers
    assert {(p.get("data-from"), p.get("data-to")) for p in paths(root)} == connections(
        diagram, skip=loggers
    )
    assert len([t for t in texts(root) if "\u2190" in t]) == len(loggers)
    for (na, a), (nb, b) in itertools.combinations(rects.items(), 2):
        assert not overlap(a, b), (na, nb)
    feedback = [p.get("data-from") for p in paths(root, "feedback")]
    assert "adaptive_compensator.v_ref" in feedback
    assert len(feedback) <= 4
