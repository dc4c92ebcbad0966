"""SVG drawings of Drake system diagrams without Graphviz.

``mmvs diagram SCENARIO --out FILE.svg`` must work where only Python and pip
are available, so this module lays out and draws a diagram itself instead of
piping :meth:`Diagram.GetGraphvizString` through the ``dot`` binary (which
pydot would need too). The drawing is the same on every machine.

Layout (a small Sugiyama scheme):

1. the graph of the top-level diagram's subsystems (plus a terminal for each
   exported input and output port) is searched depth-first from its sources;
   the edges that close a cycle (DFS back edges) are the *feedback* edges,
   unless the Eades–Lin–Smyth greedy order breaks every cycle with fewer
   edges (on the experiment's diagram: 3 feedback wires instead of the
   DFS's 9, which cut the camera → controller chain);
2. without them the graph is acyclic and each node gets a layer (a column)
   by the longest path from the sources; sources are then pulled right, next
   to their first consumer;
3. edges spanning several layers get a chain of dummy points, one per layer
   they cross, so they run between boxes, never through them;
4. the order within each layer is improved by barycentre sweeps (keeping the
   order with the fewest crossings), and vertical positions are found by
   weighted isotonic regression so that connected ports line up;
5. connections are cubic Bézier curves from an output stub (right edge) to
   an input stub (left edge) with an arrowhead; feedback edges are dashed,
   red, and routed in lanes below or above all boxes.

Text widths are estimated (0.6·font size per character, a little more for
bold); every font is ≥ 11 px so the drawing reads at 100 % zoom.

Elements carry classes for tools and tests: ``node`` groups with a
``node-box`` rectangle and ``data-name``; ``terminal`` groups with a
``terminal-box``; connection paths ``edge`` (plus ``feedback``), with
``data-from``/``data-to`` = ``"system.port"``; wires of exported ports
``export-edge``.
"""

from __future__ import annotations

import html
import itertools
import math
import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.systems.framework import Diagram, InputPortIndex, OutputPortIndex, PortDataType

#: Renderers of :func:`write_diagram_svg`.
METHODS = ("python", "graphviz")

# Fonts (px) and geometry (px).
FONT_FAMILY = "DejaVu Sans, Verdana, Arial, Helvetica, sans-serif"
TITLE_FS = 16
NAME_FS = 13
TYPE_FS = 11
PORT_FS = 11
CAPTION_FS = 11
CHAR_WIDTH = 0.6  # estimated advance per character, in units of the font size
BOLD_CHAR_WIDTH = 0.68

MARGIN = 20.0
PAD = 8.0
STUB = 10.0
PORT_PITCH = 16.0
HEADER = PAD + NAME_FS + 4.0 + TYPE_FS + 6.0
TERMINAL_H = 22.0
DUMMY_H = 8.0
LANE_PITCH = 10.0
LANE_CLEARANCE = 18.0
FEEDBACK_STEP = 10.0
CORNER = 6.0

EDGE_COLOURS = (
    "#1f77b4",
    "#2ca02c",
    "#9467bd",
    "#8c564b",
    "#17becf",
    "#393b79",
    "#637939",
    "#7f7f7f",
    "#bcbd22",
)
FEEDBACK_COLOUR = "#d62728"
EXPORT_COLOUR = "#333333"

_INVALID_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _esc(text: str) -> str:
    """``text`` made safe for XML character data and attribute values."""
    return html.escape(_INVALID_XML.sub("\ufffd", str(text)), quote=True)


def _text_width(text: str, size: float, bold: bool = False) -> float:
    return len(text) * size * (BOLD_CHAR_WIDTH if bold else CHAR_WIDTH)


def _fmt(value: float) -> str:
    text = f"{value:.1f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text


def _pt(x: float, y: float) -> str:
    return f"{_fmt(x)},{_fmt(y)}"


def short_type_name(system_type: str) -> str:
    """``drake::systems::Adder<double>`` → ``Adder``; ``pkg.mod.Class`` → ``Class``."""
    name = system_type
    while True:
        stripped = re.sub(r"<[^<>]*>", "", name)
        if stripped == name:
            break
        name = stripped
    name = re.split(r"::|\.", name)[-1].strip()
    return name or system_type


def _is_logger(system) -> bool:
    return short_type_name(system.GetSystemType()) == "VectorLogSink"


def _port_tip(port) -> str:
    if port.get_data_type() == PortDataType.kAbstractValued:
        return f"{port.get_name()} (abstract)"
    return f"{port.get_name()} [{port.size()}]"


# --------------------------------------------------------------------------- graph


@dataclass
class _Node:
    kind: str  # "system" | "input" | "output" | "dummy"
    name: str = ""
    type_name: str = ""
    note: str = ""  # e.g. how many unconnected ports are not drawn
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    input_tips: list[str] = field(default_factory=list)
    output_tips: list[str] = field(default_factory=list)
    width: float = 0.0
    height: float = 0.0
    in_offsets: list[float] = field(default_factory=list)
    out_offsets: list[float] = field(default_factory=list)
    layer: int = 0
    x: float = 0.0
    y: float = 0.0


@dataclass
class _Edge:
    src: int
    src_port: int
    dst: int
    dst_port: int
    kind: str  # "edge" (a connection) | "export" (a wire of an exported port)
    feedback: bool = False
    chain: list[int] = field(default_factory=list)  # dummy nodes, left to right
    side: int = 1  # feedback lane: +1 below, -1 above
    lane: int = 0
    x_out: float = 0.0  # feedback verticals
    x_in: float = 0.0


def _port_offsets(count: int, body_ports: int) -> list[float]:
    start = HEADER + (body_ports - count) * PORT_PITCH / 2
    return [start + PORT_PITCH * (i + 0.5) for i in range(count)]


def _system_node(system, shown_inputs: list[int], shown_outputs: list[int]) -> _Node:
    """A box for ``system`` with the given input and output ports (by index) as rows."""
    inputs = [system.get_input_port(i) for i in shown_inputs]
    outputs = [system.get_output_port(i) for i in shown_outputs]
    node = _Node(
        kind="system",
        name=system.get_name(),
        type_name=short_type_name(system.GetSystemType()),
        inputs=[p.get_name() for p in inputs],
        outputs=[p.get_name() for p in outputs],
        input_tips=[_port_tip(p) for p in inputs],
        output_tips=[_port_tip(p) for p in outputs],
    )
    omitted = system.num_input_ports() + system.num_output_ports() - len(inputs) - len(outputs)
    if omitted:
        node.note = f"+{omitted} unconnected port{'s' if omitted > 1 else ''}"
    in_w = max((_text_width(n, PORT_FS) for n in node.inputs), default=0.0)
    out_w = max((_text_width(n, PORT_FS) for n in node.outputs), default=0.0)
    node.width = 2 * PAD + max(
        _text_width(node.name, NAME_FS, bold=True),
        _text_width(node.type_name, TYPE_FS),
        _text_width(node.note, PORT_FS),
        in_w + out_w + 20.0,
        60.0,
    )
    body = max(len(node.inputs), len(node.outputs))
    node.height = HEADER + body * PORT_PITCH + (4.0 if body else 0.0)
    if node.note:
        node.height += PORT_PITCH
    node.in_offsets = _port_offsets(len(node.inputs), body)
    node.out_offsets = _port_offsets(len(node.outputs), body)
    return node


def _terminal_node(kind: str, port) -> _Node:
    name = port.get_name()
    node = _Node(kind=kind, name=name, type_name=_port_tip(port))
    node.width = max(_text_width(name, PORT_FS) + 2 * PAD + 6.0, 40.0)
    node.height = TERMINAL_H
    if kind == "input":
        node.outputs, node.output_tips, node.out_offsets = (
            [name],
            [node.type_name],
            [TERMINAL_H / 2],
        )
    else:
        node.inputs, node.input_tips, node.in_offsets = [name], [node.type_name], [TERMINAL_H / 2]
    return node


@dataclass
class _Graph:
    nodes: list[_Node]
    edges: list[_Edge]
    hidden_loggers: list[tuple[str, str]]  # (logger name, source "system.port")


def _build_graph(diagram: Diagram, hide_loggers: bool, hide_unconnected: bool) -> _Graph:
    systems = list(diagram.GetSystems())
    hidden = {s.get_name() for s in systems if hide_loggers and _is_logger(s)}
    connection_map = diagram.connection_map()
    input_locators = [
        (diagram.get_input_port(i), list(diagram.GetInputPortLocators(InputPortIndex(i))))
        for i in range(diagram.num_input_ports())
    ]
    output_locators = [
        (diagram.get_output_port(i), diagram.get_output_port_locator(OutputPortIndex(i)))
        for i in range(diagram.num_output_ports())
    ]
    # Ports in use (wired to anything, hidden loggers included, or exported).
    used_in: set[tuple[str, int]] = set()
    used_out: set[tuple[str, int]] = set()
    for (dst, i), (src, j) in connection_map.items():
        used_in.add((dst.get_name(), int(i)))
        used_out.add((src.get_name(), int(j)))
    for _, locators in input_locators:
        used_in.update((s.get_name(), int(i)) for s, i in locators)
    for _, (s, j) in output_locators:
        used_out.add((s.get_name(), int(j)))

    nodes: list[_Node] = []
    index: dict[str, int] = {}
    in_row: dict[tuple[str, int], int] = {}  # (system, port index) → row in its box
    out_row: dict[tuple[str, int], int] = {}
    for system in systems:
        name = system.get_name()
        if name in hidden:
            continue
        shown_in = [
            i
            for i in range(system.num_input_ports())
            if not hide_unconnected or (name, i) in used_in
        ]
        shown_out = [
            j
            for j in range(system.num_output_ports())
            if not hide_unconnected or (name, j) in used_out
        ]
        in_row.update({(name, i): r for r, i in enumerate(shown_in)})
        out_row.update({(name, j): r for r, j in enumerate(shown_out)})
        index[name] = len(nodes)
        nodes.append(_system_node(system, shown_in, shown_out))

    edges: list[_Edge] = []
    sources: dict[str, str] = {}
    for (dst_sys, dst_port), (src_sys, src_port) in connection_map.items():
        src_name, dst_name = src_sys.get_name(), dst_sys.get_name()
        if dst_name in hidden:
            sources[dst_name] = f"{src_name}.{src_sys.get_output_port(int(src_port)).get_name()}"
            continue
        src_key, dst_key = (src_name, int(src_port)), (dst_name, int(dst_port))
        edges.append(
            _Edge(index[src_name], out_row[src_key], index[dst_name], in_row[dst_key], "edge")
        )
    for port, locators in input_locators:
        for system, _ in locators:
            if system.get_name() in hidden:
                sources[system.get_name()] = f"diagram input {port.get_name()}"
        locators = [(s, int(i)) for s, i in locators if s.get_name() not in hidden]
        if not locators:
            continue
        terminal = len(nodes)
        nodes.append(_terminal_node("input", port))
        for system, i in locators:
            row = in_row[(system.get_name(), i)]
            edges.append(_Edge(terminal, 0, index[system.get_name()], row, "export"))
    for port, (system, j) in output_locators:
        terminal = len(nodes)
        nodes.append(_terminal_node("output", port))
        row = out_row[(system.get_name(), int(j))]
        edges.append(_Edge(index[system.get_name()], row, terminal, 0, "export"))

    edges.sort(key=lambda e: (e.src, e.src_port, e.dst, e.dst_port))
    loggers = [(s.get_name(), sources.get(s.get_name(), "(unconnected)")) for s in systems]
    loggers = [(name, source) for name, source in loggers if name in hidden]
    return _Graph(nodes, edges, loggers)


# --------------------------------------------------------------------------- layout


def _dfs_feedback(graph: _Graph) -> tuple[set[int], list[int]]:
    """Back edges of a depth-first search from the sources, and the DFS preorder."""
    n = len(graph.nodes)
    adjacency: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    has_input = [False] * n
    for k, e in enumerate(graph.edges):
        adjacency[e.src].append((k, e.dst))
        if e.src != e.dst:
            has_input[e.dst] = True
    terminals = [i for i, node in enumerate(graph.nodes) if node.kind == "input"]
    roots = terminals + [i for i in range(n) if not has_input[i]] + list(range(n))
    state = [0] * n  # 0 unvisited, 1 on the stack, 2 done
    preorder: list[int] = []
    back: set[int] = set()
    for root in roots:
        if state[root]:
            continue
        state[root] = 1
        preorder.append(root)
        stack = [(root, iter(adjacency[root]))]
        while stack:
            u, successors = stack[-1]
            for k, v in successors:
                if state[v] == 0:
                    state[v] = 1
                    preorder.append(v)
                    stack.append((v, iter(adjacency[v])))
                    break
                if state[v] == 1:
                    back.add(k)
            else:
                state[u] = 2
                stack.pop()
    return back, preorder


def _greedy_feedback(graph: _Graph) -> set[int]:
    """Edges against the Eades–Lin–Smyth order (a greedy small feedback arc set).

    Sinks are peeled off to the end and sources to the front; when neither is
    left, the node with the largest out-degree − in-degree goes to the front.
    """
    n = len(graph.nodes)
    outdeg, indeg = [0] * n, [0] * n
    succ: list[list[int]] = [[] for _ in range(n)]
    pred: list[list[int]] = [[] for _ in range(n)]
    for e in graph.edges:
        if e.src != e.dst:
            outdeg[e.src] += 1
            indeg[e.dst] += 1
            succ[e.src].append(e.dst)
            pred[e.dst].append(e.src)
    remaining = set(range(n))
    front: list[int] = []
    back: list[int] = []

    def remove(v: int) -> None:
        remaining.discard(v)
        for w in succ[v]:
            indeg[w] -= 1
        for u in pred[v]:
            outdeg[u] -= 1

    while remaining:
        peeled = True
        while peeled:
            peeled = False
            for v in sorted(remaining):
                if v in remaining and outdeg[v] == 0:
                    back.append(v)
                    remove(v)
                    peeled = True
            for v in sorted(remaining):
                if v in remaining and indeg[v] == 0:
                    front.append(v)
                    remove(v)
                    peeled = True
        if remaining:
            v = max(sorted(remaining), key=lambda u: outdeg[u] - indeg[u])
            front.append(v)
            remove(v)
    position = {v: k for k, v in enumerate(front + back[::-1])}
    return {k for k, e in enumerate(graph.edges) if position[e.src] >= position[e.dst]}


def _mark_feedback(graph: _Graph) -> list[int]:
    """Mark feedback edges so that the rest is acyclic; return the DFS preorder.

    The DFS back edges are used unless the greedy order breaks every cycle
    with fewer edges (a DFS can cut a long loop at an awkward place).
    """
    back, preorder = _dfs_feedback(graph)
    greedy = _greedy_feedback(graph)
    chosen = greedy if len(greedy) < len(back) else back
    for k in chosen:
        graph.edges[k].feedback = True
    return preorder


def _assign_layers(graph: _Graph) -> None:
    nodes = graph.nodes
    n = len(nodes)
    real = [i for i, node in enumerate(nodes) if node.kind == "system"]
    forward = [
        e
        for e in graph.edges
        if not e.feedback and nodes[e.src].kind == "system" and nodes[e.dst].kind == "system"
    ]
    preds: list[list[int]] = [[] for _ in range(n)]
    succs: list[list[int]] = [[] for _ in range(n)]
    indegree = [0] * n
    for e in forward:
        preds[e.dst].append(e.src)
        succs[e.src].append(e.dst)
        indegree[e.dst] += 1
    order = [i for i in real if indegree[i] == 0]
    k = 0
    while k < len(order):
        for v in succs[order[k]]:
            indegree[v] -= 1
            if indegree[v] == 0:
                order.append(v)
        k += 1
    layer = [0] * n
    for v in order:
        layer[v] = max((layer[u] + 1 for u in preds[v]), default=0)
    for v in reversed(order):  # pull sources next to their first consumer
        if not preds[v] and succs[v]:
            layer[v] = max(layer[v], min(layer[s] for s in succs[v]) - 1)
    used = sorted({layer[i] for i in real})  # keep the columns consecutive
    compact = {value: k for k, value in enumerate(used)}
    layer = [compact.get(value, 0) for value in layer]
    shift = 1 if any(node.kind == "input" for node in nodes) else 0
    last = max((layer[i] + shift for i in real), default=shift - 1)
    for i, node in enumerate(nodes):
        if node.kind == "system":
            node.layer = layer[i] + shift
        elif node.kind == "input":
            node.layer = 0
        else:
            node.layer = last + 1


def _insert_dummies(graph: _Graph) -> None:
    for e in graph.edges:
        if e.feedback:
            continue
        for layer in range(graph.nodes[e.src].layer + 1, graph.nodes[e.dst].layer):
            e.chain.append(len(graph.nodes))
            graph.nodes.append(
                _Node(
                    kind="dummy",
                    height=DUMMY_H,
                    in_offsets=[DUMMY_H / 2],
                    out_offsets=[DUMMY_H / 2],
                    layer=layer,
                )
            )


def _segments(graph: _Graph) -> list[tuple[int, int, int, int]]:
    """(left node, its output index, right node, its input index) between adjacent layers."""
    result = []
    for e in graph.edges:
        if e.feedback:
            continue
        points = [(e.src, e.src_port), *((d, 0) for d in e.chain), (e.dst, e.dst_port)]
        for (a, pa), (b, _) in itertools.pairwise(points):
            pb = e.dst_port if b == e.dst else 0
            result.append((a, pa, b, pb))
    return result


def _fraction(count: int, index: int) -> float:
    return (index + 1) / (max(count, 1) + 1)


def _crossings(layers, segments, nodes) -> int:
    rank = {v: r for layer in layers for r, v in enumerate(layer)}
    by_gap: dict[int, list[tuple[float, float]]] = {}
    for a, pa, b, pb in segments:
        top = rank[a] + _fraction(len(nodes[a].outputs) or 1, pa)
        bottom = rank[b] + _fraction(len(nodes[b].inputs) or 1, pb)
        by_gap.setdefault(nodes[a].layer, []).append((top, bottom))
    count = 0
    for pairs in by_gap.values():
        for i in range(len(pairs)):
            for j in range(i + 1, len(pairs)):
                if (pairs[i][0] - pairs[j][0]) * (pairs[i][1] - pairs[j][1]) < 0:
                    count += 1
    return count


def _order_layers(graph: _Graph, preorder: list[int], sweeps: int = 4) -> list[list[int]]:
    nodes = graph.nodes
    num_layers = max(node.layer for node in nodes) + 1
    first_seen = {v: k for k, v in enumerate(preorder)}
    # Dummies follow their edge's source in the initial order.
    for e in graph.edges:
        for d in e.chain:
            first_seen[d] = first_seen.get(e.src, 0) + 0.5
    layers: list[list[int]] = [[] for _ in range(num_layers)]
    for i, node in enumerate(nodes):
        layers[node.layer].append(i)
    for layer in layers:
        layer.sort(key=lambda v: first_seen.get(v, len(nodes)))
    segments = _segments(graph)
    best = [list(layer) for layer in layers]
    best_count = _crossings(best, segments, nodes)

    def sweep(down: bool) -> None:
        rank = {v: r for layer in layers for r, v in enumerate(layer)}
        span = range(1, num_layers) if down else range(num_layers - 2, -1, -1)
        for level in span:
            sums: dict[int, list[float]] = {}
            for a, pa, b, pb in segments:
                if down and nodes[b].layer == level:
                    pos = rank[a] + _fraction(len(nodes[a].outputs) or 1, pa)
                    sums.setdefault(b, []).append(pos)
                elif not down and nodes[a].layer == level:
                    pos = rank[b] + _fraction(len(nodes[b].inputs) or 1, pb)
                    sums.setdefault(a, []).append(pos)
            key = {
                v: (sum(sums[v]) / len(sums[v]) if v in sums else float(r))
                for r, v in enumerate(layers[level])
            }
            layers[level].sort(key=lambda v: key[v])
            for r, v in enumerate(layers[level]):
                rank[v] = r

    for _ in range(sweeps):
        for down in (True, False):
            sweep(down)
            count = _crossings(layers, segments, nodes)
            if count < best_count:
                best, best_count = [list(layer) for layer in layers], count
    return best


def _isotonic(values: list[float], weights: list[float]) -> list[float]:
    """Weighted least-squares nondecreasing fit (pool adjacent violators)."""
    blocks: list[list[float]] = []  # [weighted sum, weight, count]
    for v, w in zip(values, weights, strict=True):
        blocks.append([w * v, w, 1])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            s, w2, c = blocks.pop()
            blocks[-1][0] += s
            blocks[-1][1] += w2
            blocks[-1][2] += c
    fit: list[float] = []
    for s, w, c in blocks:
        fit.extend([s / w] * int(c))
    return fit


def _separation(a: _Node, b: _Node) -> float:
    dummies = (a.kind == "dummy") + (b.kind == "dummy")
    return (26.0, 14.0, 8.0)[dummies]


def _place_vertically(graph: _Graph, layers: list[list[int]]) -> None:
    nodes = graph.nodes
    segments = _segments(graph)
    for layer in layers:
        y = 0.0
        for v in layer:
            nodes[v].y = y
            y += nodes[v].height + 26.0
    tallest = max(sum(nodes[v].height + 26.0 for v in layer) for layer in layers)
    for layer in layers:  # centre the columns on the tallest one
        height = sum(nodes[v].height + 26.0 for v in layer)
        for v in layer:
            nodes[v].y += (tallest - height) / 2

    def settle(layer: list[int], use_left: bool, use_right: bool) -> None:
        members = set(layer)
        wanted: dict[int, list[float]] = {}
        for a, pa, b, pb in segments:
            if use_left and b in members:
                y = nodes[a].y + nodes[a].out_offsets[pa] - nodes[b].in_offsets[pb]
                wanted.setdefault(b, []).append(y)
            if use_right and a in members:
                y = nodes[b].y + nodes[b].in_offsets[pb] - nodes[a].out_offsets[pa]
                wanted.setdefault(a, []).append(y)
        offsets, values, weights = [], [], []
        offset = 0.0
        for r, v in enumerate(layer):
            if r:
                offset += nodes[layer[r - 1]].height + _separation(nodes[layer[r - 1]], nodes[v])
            offsets.append(offset)
            if v in wanted:
                values.append(sum(wanted[v]) / len(wanted[v]) - offset)
                weights.append(float(len(wanted[v])))
            else:  # no neighbour on that side: stay (a tiny weight lets it yield)
                values.append(nodes[v].y - offset)
                weights.append(1e-3)
        for v, z, offset in zip(layer, _isotonic(values, weights), offsets, strict=True):
            nodes[v].y = z + offset

    num_layers = len(layers)
    for use_left, use_right in [(True, False), (False, True)] * 3 + [(True, True)] * 2:
        span = range(num_layers) if use_left else range(num_layers - 1, -1, -1)
        for level in span:
            settle(layers[level], use_left, use_right)
    top = min(node.y for node in nodes)
    for node in nodes:
        node.y -= top


def _route_feedback(graph: _Graph) -> tuple[int, int]:
    """Choose a side and a lane for each feedback edge; return the lane counts (above, below)."""
    nodes = graph.nodes
    bottom = max(node.y + node.height for node in nodes)
    feedback = [e for e in graph.edges if e.feedback]
    for e in feedback:
        y1 = nodes[e.src].y + nodes[e.src].out_offsets[e.src_port]
        y2 = nodes[e.dst].y + nodes[e.dst].in_offsets[e.dst_port]
        e.side = 1 if (y1 + y2) / 2 >= bottom / 2 else -1
    counts = []
    for side in (-1, 1):
        group = [e for e in feedback if e.side == side]
        group.sort(key=lambda e: (nodes[e.src].layer - nodes[e.dst].layer, e.src, e.dst))
        for lane, e in enumerate(group):
            e.lane = lane
        counts.append(len(group))
    return counts[0], counts[1]


def _place_horizontally(
    graph: _Graph, layers: list[list[int]]
) -> tuple[float, list[tuple[float, float]]]:
    """Set x of every node and of the feedback verticals.

    Returns the content width and each column's (left, right) x.
    """
    nodes = graph.nodes
    num_layers = len(layers)
    widths = [max((nodes[v].width for v in layer), default=0.0) for layer in layers]
    # Feedback verticals: after the source's layer, before the destination's.
    leaving: list[list[_Edge]] = [[] for _ in range(num_layers)]
    entering: list[list[_Edge]] = [[] for _ in range(num_layers)]
    for e in graph.edges:
        if e.feedback:
            leaving[nodes[e.src].layer].append(e)
            entering[nodes[e.dst].layer].append(e)
    for group in leaving + entering:
        group.sort(key=lambda e: (e.side, e.lane))
    rise = [0.0] * num_layers
    for a, pa, b, pb in _segments(graph):
        dy = abs(nodes[a].y + nodes[a].out_offsets[pa] - nodes[b].y - nodes[b].in_offsets[pb])
        rise[nodes[a].layer] = max(rise[nodes[a].layer], dy)
    lefts = []
    x = MARGIN + STUB + (12.0 + FEEDBACK_STEP * len(entering[0]) if entering[0] else 0.0)
    for level in range(num_layers):
        lefts.append(x)
        x += widths[level]
        if level < num_layers - 1:
            curve = min(max(48.0, 48.0 + 0.12 * rise[level]), 160.0)
            feedback = FEEDBACK_STEP * (len(leaving[level]) + len(entering[level + 1]))
            x += 2 * STUB + curve + feedback
    width = x + STUB + (12.0 + FEEDBACK_STEP * len(leaving[-1]) if leaving[-1] else 0.0)
    for level, layer in enumerate(layers):
        for v in layer:
            node = nodes[v]
            if node.kind == "dummy":
                node.x, node.width = lefts[level], widths[level]
            else:
                node.x = lefts[level] + (widths[level] - node.width) / 2
    for level in range(num_layers):
        right = lefts[level] + widths[level] + STUB + 12.0
        for k, e in enumerate(leaving[level]):
            e.x_out = right + FEEDBACK_STEP * k
        left = lefts[level] - STUB - 12.0
        for k, e in enumerate(entering[level]):
            e.x_in = left - FEEDBACK_STEP * k
    columns = [(lefts[k], lefts[k] + widths[k]) for k in range(num_layers)]
    return width + MARGIN, columns


# --------------------------------------------------------------------------- drawing


def _edge_path(graph: _Graph, e: _Edge, columns, lanes_y: dict[int, float]) -> str:
    """SVG path data of a wire, from the output stub's tip to the input stub's tip.

    A forward wire runs straight to its column's right border, then by cubic
    Béziers between columns, straight across each column it passes (at its
    dummy's height). A feedback wire goes round: right into the gap, along its
    lane below (or above) every box, and back in from the left.
    """
    nodes = graph.nodes
    src, dst = nodes[e.src], nodes[e.dst]
    x1 = src.x + src.width + STUB
    y1 = src.y + src.out_offsets[e.src_port]
    x2 = dst.x - STUB
    y2 = dst.y + dst.in_offsets[e.dst_port]
    if e.feedback:
        s = e.side
        lane = lanes_y[s] + s * LANE_PITCH * e.lane
        xo, xi, r = e.x_out, e.x_in, CORNER
        return " ".join(
            [
                f"M{_pt(x1, y1)} L{_pt(xo - r, y1)}",
                f"Q{_pt(xo, y1)} {_pt(xo, y1 + s * r)} L{_pt(xo, lane - s * r)}",
                f"Q{_pt(xo, lane)} {_pt(xo - r, lane)} L{_pt(xi + r, lane)}",
                f"Q{_pt(xi, lane)} {_pt(xi, lane - s * r)} L{_pt(xi, y2 + s * r)}",
                f"Q{_pt(xi, y2)} {_pt(xi + r, y2)} L{_pt(x2, y2)}",
            ]
        )
    parts = [f"M{_fmt(x1)},{_fmt(y1)}"]
    x, y = columns[src.layer][1] + STUB, y1
    if x > x1:
        parts.append(f"L{_fmt(x)},{_fmt(y)}")
    stops = [(nodes[d].layer, nodes[d].y + DUMMY_H / 2) for d in e.chain] + [(dst.layer, y2)]
    for level, y_next in stops:
        left, right = columns[level]
        x_next = left - STUB
        dx = max(20.0, (x_next - x) / 2)
        parts.append(
            f"C{_fmt(x + dx)},{_fmt(y)} {_fmt(x_next - dx)},{_fmt(y_next)} "
            f"{_fmt(x_next)},{_fmt(y_next)}"
        )
        x, y = right + STUB, y_next
        if level != dst.layer:
            parts.append(f"L{_fmt(x)},{_fmt(y)}")
    if x2 > columns[dst.layer][0] - STUB:
        parts.append(f"L{_fmt(x2)},{_fmt(y2)}")
    return " ".join(parts)


def _marker(marker_id: str, colour: str) -> str:
    return (
        f'<marker id="{marker_id}" viewBox="0 0 10 10" refX="10" refY="5" '
        f'markerWidth="7" markerHeight="7" markerUnits="userSpaceOnUse" orient="auto">'
        f'<path d="M0,0 L10,5 L0,10 z" fill="{colour}"/></marker>'
    )


def _label(node: _Node, port: int, output: bool) -> str:
    if node.kind in ("input", "output"):
        return node.name
    return node.outputs[port] if output else node.inputs[port]


def _draw_system(node: _Node, ident: int) -> list[str]:
    x, y, w, h = node.x, node.y, node.width, node.height
    tip = f"{node.name} ({node.type_name})"
    out = [
        f'<g class="node" id="node{ident}" data-name="{_esc(node.name)}">',
        f"<title>{_esc(tip)}</title>",
        f'<rect class="node-box" x="{_fmt(x)}" y="{_fmt(y)}" width="{_fmt(w)}" '
        f'height="{_fmt(h)}" rx="4" fill="#f4f6fb" stroke="#44546a" stroke-width="1.2"/>',
        f'<text class="node-name" x="{_fmt(x + w / 2)}" y="{_fmt(y + PAD + NAME_FS - 2)}" '
        f'font-size="{NAME_FS}" font-weight="bold" text-anchor="middle" fill="#1b2433">'
        f"{_esc(node.name)}</text>",
        f'<text class="node-type" x="{_fmt(x + w / 2)}" '
        f'y="{_fmt(y + PAD + NAME_FS + 4 + TYPE_FS - 2)}" font-size="{TYPE_FS}" '
        f'font-style="italic" text-anchor="middle" fill="#5a6577">{_esc(node.type_name)}</text>',
    ]
    if node.inputs or node.outputs:
        line_y = y + HEADER - 3
        out.append(
            f'<line x1="{_fmt(x)}" y1="{_fmt(line_y)}" x2="{_fmt(x + w)}" y2="{_fmt(line_y)}" '
            f'stroke="#c9d0dc" stroke-width="1"/>'
        )
    for name, tip_text, off in zip(node.inputs, node.input_tips, node.in_offsets, strict=True):
        py = y + off
        out.append(
            f'<g class="port input-port"><title>{_esc(tip_text)}</title>'
            f'<line x1="{_fmt(x - STUB)}" y1="{_fmt(py)}" x2="{_fmt(x)}" y2="{_fmt(py)}" '
            f'stroke="#44546a" stroke-width="1.2"/>'
            f'<text x="{_fmt(x + 5)}" y="{_fmt(py + 4)}" font-size="{PORT_FS}" '
            f'fill="#26303f">{_esc(name)}</text></g>'
        )
    for name, tip_text, off in zip(node.outputs, node.output_tips, node.out_offsets, strict=True):
        py = y + off
        out.append(
            f'<g class="port output-port"><title>{_esc(tip_text)}</title>'
            f'<line x1="{_fmt(x + w)}" y1="{_fmt(py)}" x2="{_fmt(x + w + STUB)}" '
            f'y2="{_fmt(py)}" stroke="#44546a" stroke-width="1.2"/>'
            f'<text x="{_fmt(x + w - 5)}" y="{_fmt(py + 4)}" font-size="{PORT_FS}" '
            f'text-anchor="end" fill="#26303f">{_esc(name)}</text></g>'
        )
    if node.note:
        out.append(
            f'<text class="node-note" x="{_fmt(x + w / 2)}" y="{_fmt(y + h - 7)}" '
            f'font-size="{PORT_FS}" font-style="italic" text-anchor="middle" '
            f'fill="#5a6577">{_esc(node.note)}</text>'
        )
    out.append("</g>")
    return out


def _draw_terminal(node: _Node, ident: int) -> list[str]:
    x, y, w, h = node.x, node.y, node.width, node.height
    kind = "diagram input" if node.kind == "input" else "diagram output"
    if node.kind == "input":
        stub = (x + w, x + w + STUB)
    else:
        stub = (x - STUB, x)
    return [
        f'<g class="terminal terminal-{node.kind}" id="node{ident}" '
        f'data-name="{_esc(node.name)}">',
        f"<title>{_esc(f'{kind} {node.type_name}')}</title>",
        f'<rect class="terminal-box" x="{_fmt(x)}" y="{_fmt(y)}" width="{_fmt(w)}" '
        f'height="{_fmt(h)}" rx="{_fmt(h / 2)}" fill="#fff5d6" stroke="#a08020" '
        f'stroke-width="1.2"/>',
        f'<text x="{_fmt(x + w / 2)}" y="{_fmt(y + h / 2 + 4)}" font-size="{PORT_FS}" '
        f'text-anchor="middle" fill="#4a3b00">{_esc(node.name)}</text>',
        f'<line x1="{_fmt(stub[0])}" y1="{_fmt(y + h / 2)}" x2="{_fmt(stub[1])}" '
        f'y2="{_fmt(y + h / 2)}" stroke="#a08020" stroke-width="1.2"/>',
        "</g>",
    ]


def _caption_lines(graph: _Graph, width: float) -> tuple[list[str], list[list[str]]]:
    """Heading lines and the hidden loggers' entries in columns."""
    heading = []
    if any(e.feedback for e in graph.edges):
        heading.append(
            "Dashed red wires close feedback loops (drawn against the left-to-right flow)."
        )
    entries = [f"{name} \u2190 {source}" for name, source in graph.hidden_loggers]
    if not entries:
        return heading, []
    heading.append(f"Logged signals ({len(entries)} VectorLogSink blocks, not drawn):")
    entry_w = max(_text_width(t, CAPTION_FS) for t in entries) + 24.0
    ncols = max(1, min(len(entries), int((width - 2 * MARGIN) // entry_w)))
    nrows = math.ceil(len(entries) / ncols)
    columns = [entries[c * nrows : (c + 1) * nrows] for c in range(ncols)]
    return heading, columns


def diagram_to_svg(
    diagram: Diagram,
    title: str | None = None,
    hide_loggers: bool = False,
    hide_unconnected_ports: bool = False,
) -> str:
    """An SVG drawing of a Diagram's top-level subsystems and their connections.

    Parameters
    ----------
    diagram : a built Drake Diagram. Nested diagrams are drawn as one box.
    title : heading of the drawing; default the diagram's name.
    hide_loggers : leave out the VectorLogSink blocks and their wires; a caption
        then lists each logger with the output it records.
    hide_unconnected_ports : draw only the ports that are wired (to anything,
        hidden loggers included) or exported; a box notes how many it leaves
        out (a MultibodyPlant has dozens of ports, most of them unused).

    Returns
    -------
    The SVG document as a string (UTF-8, standalone). Sizes are in px: boxes
    are sized to their labels, all fonts are ≥ 11 px.
    """
    graph = _build_graph(diagram, hide_loggers, hide_unconnected_ports)
    title = diagram.get_name() if title is None else title
    if graph.nodes:
        preorder = _mark_feedback(graph)
        _assign_layers(graph)
        _insert_dummies(graph)
        layers = _order_layers(graph, preorder)
        _place_vertically(graph, layers)
        above, below = _route_feedback(graph)
        content_w, columns_x = _place_horizontally(graph, layers)
        content_h = max(node.y + node.height for node in graph.nodes)
    else:
        above, below, content_w, content_h = 0, 0, 2 * MARGIN, 0.0
        columns_x = []

    title_h = TITLE_FS + 14.0 if title else 0.0
    top = MARGIN + title_h + (LANE_CLEARANCE + LANE_PITCH * (above - 1) if above else 0.0)
    for node in graph.nodes:
        node.y += top
    lanes_y = {-1: top - LANE_CLEARANCE, 1: top + content_h + LANE_CLEARANCE}
    bottom = top + content_h + (LANE_CLEARANCE + LANE_PITCH * (below - 1) if below else 0.0)

    width = max(
        content_w,
        2 * MARGIN + _text_width(title or "", TITLE_FS, bold=True),
    )
    heading, columns = _caption_lines(graph, width)
    if columns:
        width = max(width, 2 * MARGIN + max(_text_width(t, CAPTION_FS) for t in heading))
        col_w = max(_text_width(t, CAPTION_FS) for c in columns for t in c) + 24.0
        width = max(width, 2 * MARGIN + col_w * len(columns))
    elif heading:
        width = max(width, 2 * MARGIN + max(_text_width(t, CAPTION_FS) for t in heading))
    line_h = CAPTION_FS + 5.0
    caption_rows = len(heading) + (max(len(c) for c in columns) if columns else 0)
    caption_y = bottom + 24.0  # baseline of the first caption line
    if caption_rows:
        height = caption_y + (caption_rows - 1) * line_h + MARGIN
    else:
        height = bottom + MARGIN

    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{_fmt(width)}" height="{_fmt(height)}" '
        f'viewBox="0 0 {_fmt(width)} {_fmt(height)}" font-family="{FONT_FAMILY}">',
        f"<title>{_esc(title or 'diagram')}</title>",
        "<defs>",
        *(_marker(f"arrow{k}", c) for k, c in enumerate(EDGE_COLOURS)),
        _marker("arrow-feedback", FEEDBACK_COLOUR),
        _marker("arrow-export", EXPORT_COLOUR),
        "</defs>",
        f'<rect class="background" x="0" y="0" width="{_fmt(width)}" height="{_fmt(height)}" '
        f'fill="#ffffff"/>',
    ]
    if title:
        out.append(
            f'<text class="title" x="{_fmt(MARGIN)}" y="{_fmt(MARGIN + TITLE_FS)}" '
            f'font-size="{TITLE_FS}" font-weight="bold" fill="#1b2433">{_esc(title)}</text>'
        )
    for ident, node in enumerate(graph.nodes):
        if node.kind == "system":
            out.extend(_draw_system(node, ident))
        elif node.kind in ("input", "output"):
            out.extend(_draw_terminal(node, ident))
    colour_of: dict[tuple[int, int], int] = {}  # one colour per output port, in turn
    for e in graph.edges:
        src, dst = graph.nodes[e.src], graph.nodes[e.dst]
        frm = f"{src.name}.{_label(src, e.src_port, True)}"
        to = f"{dst.name}.{_label(dst, e.dst_port, False)}"
        if e.kind == "export":
            cls, colour, marker, dash = "export-edge", EXPORT_COLOUR, "arrow-export", ""
        elif e.feedback:
            cls, colour, marker = "edge feedback", FEEDBACK_COLOUR, "arrow-feedback"
            dash = ' stroke-dasharray="6,4"'
        else:
            k = colour_of.setdefault((e.src, e.src_port), len(colour_of) % len(EDGE_COLOURS))
            cls, colour, marker, dash = "edge", EDGE_COLOURS[k], f"arrow{k}", ""
        out.append(
            f'<path class="{cls}" d="{_edge_path(graph, e, columns_x, lanes_y)}" fill="none" '
            f'stroke="{colour}" stroke-width="1.4"{dash} marker-end="url(#{marker})" '
            f'data-from="{_esc(frm)}" data-to="{_esc(to)}"><title>{_esc(frm)} \u2192 '
            f"{_esc(to)}</title></path>"
        )
    y = caption_y
    for text in heading:
        out.append(
            f'<text class="caption" x="{_fmt(MARGIN)}" y="{_fmt(y)}" font-size="{CAPTION_FS}" '
            f'fill="#333333">{_esc(text)}</text>'
        )
        y += line_h
    if columns:
        col_w = max(_text_width(t, CAPTION_FS) for c in columns for t in c) + 24.0
        for c, entries in enumerate(columns):
            for r, text in enumerate(entries):
                out.append(
                    f'<text class="caption logged-signal" x="{_fmt(MARGIN + 12 + c * col_w)}" '
                    f'y="{_fmt(y + r * line_h)}" font-size="{CAPTION_FS}" fill="#333333">'
                    f"{_esc(text)}</text>"
                )
    out.append("</svg>")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- files


def _graphviz_svg(diagram: Diagram) -> str:
    """``diagram.GetGraphvizString() | dot -Tsvg``; needs the Graphviz ``dot`` binary."""
    dot = shutil.which("dot")
    if dot is None:
        raise FileNotFoundError(
            "method='graphviz' needs the Graphviz 'dot' binary on PATH; "
            "use method='python' (the default) instead"
        )
    result = subprocess.run(
        [dot, "-Tsvg"],
        input=diagram.GetGraphvizString(max_depth=1),
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    if result.returncode != 0:
        raise RuntimeError(f"dot -Tsvg failed: {result.stderr.strip()}")
    return result.stdout


def _scenario_title(scenario, diagram: Diagram) -> str:
    details = []
    robot = getattr(scenario, "robot", None)
    if robot is not None and hasattr(robot, "plant"):
        details.append(f"plant={robot.plant}")
    if hasattr(scenario, "camera_type"):
        details.append(f"camera={scenario.camera_type}")
    adaptive = getattr(scenario, "adaptive", None)
    if adaptive is not None and hasattr(adaptive, "mode"):
        details.append(f"controller={adaptive.mode}")
    name = getattr(scenario, "name", diagram.get_name())
    return f"{name}: {diagram.get_name()}" + (f" ({', '.join(details)})" if details else "")


def write_diagram_svg(scenario, path: str | Path, method: str = "python") -> Path:
    """Build the experiment's diagram for ``scenario`` and write it as SVG.

    Parameters
    ----------
    scenario : a ``mmvs_drake.scenarios.scenario.Scenario``; the diagram comes
        from ``mmvs_drake.experiments.diagram.build_diagram(scenario)``.
    path : the SVG file to write (parent folders are created).
    method : "python" (default, this module's renderer; loggers are listed in
        a caption instead of drawn, unconnected ports are counted, not drawn)
        or "graphviz" (``dot -Tsvg`` of Drake's
        Graphviz string; needs the ``dot`` binary).

    Returns
    -------
    The path written.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    from mmvs_drake.experiments.diagram import build_diagram

    diagram = build_diagram(scenario).diagram
    if method == "graphviz":
        svg = _graphviz_svg(diagram)
    else:
        svg = diagram_to_svg(
            diagram,
            title=_scenario_title(scenario, diagram),
            hide_loggers=True,
            hide_unconnected_ports=True,
        )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(svg, encoding="utf-8")
    return out
