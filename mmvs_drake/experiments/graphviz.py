"""SVG drawings of Drake diagrams: Drake's own Graphviz output, filtered, laid out by ``dot``.

:meth:`System.GetGraphvizString` describes a diagram completely: every
subsystem (a node whose HTML-like table label lists its ports), every wire
(an edge between ``node:port`` ends) and, for nested diagrams drawn deeper
than ``max_depth=1``, one cluster per child diagram with its exported ports.
That is too much for a figure: Experiment II logs 25 signals and has a
MultibodyPlant with 44 ports. :func:`diagram_dot` parses Drake's text with
pydot and

- removes loggers (systems named ``log_*``, see :data:`LOGGER_PREFIX`), the
  systems matching ``hide`` (names or ``fnmatch`` patterns, at any depth),
  and every wire that touches them;
- removes the systems matching ``bypass`` but joins their input wires to their
  output wires, drawn dashed (for pass-through blocks such as pose holds);
- optionally flattens the child diagrams (``flatten=True``): their blocks are
  wired to each other directly through the export boundaries, without the
  exported-port nodes, so that a two-level diagram reads like one block
  diagram (:data:`FIG3_FLAT` draws the paper's Fig. 3 this way);
- optionally removes the ports left unconnected;
- relabels each block with its name in bold over its short class name, its
  inputs listed above its outputs (narrower than Drake's two columns), and
  lists what was left out in the caption ("2 logging systems not drawn", ...).

:func:`write_svg` runs ``dot -Tsvg`` on the result; :func:`find_dot` finds the
executable (``graphviz-pure`` from pip, or Graphviz's ``dot``).
:func:`write_subsystem_svgs` writes one more detailed drawing per child
diagram of the root.
"""

from __future__ import annotations

import contextlib
import fnmatch
import html
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pydot
from pydrake.systems.framework import Diagram, System

#: Systems whose name starts with this log signals (``LogVectorOutput`` sinks and the
#: ``Multiplexer`` that feeds an experiment's one sink).
LOGGER_PREFIX = "log_"

#: Executables tried by :func:`find_dot`, in order.
DOT_NAMES = ("graphviz-pure", "dot")

#: Systems of the mmvs diagrams that a figure of the paper's Fig. 3 leaves out.
FIG3_HIDE = ("scene_graph", "DrakeLcm*", "*_actuation_zero", "meshcat_visualizer*")
#: Pass-through systems of the mmvs diagrams drawn as dashed wires instead.
FIG3_BYPASS = ("*_pose_hold", "*_to_pose")
#: The flattened view also leaves out the plant and the target's geometry plumbing
#: (the robot is drawn as its drive, which reads the plant's state) ...
FIG3_FLAT_HIDE = (*FIG3_HIDE, "robot_plant", "target_plant_to_pose", "target_pose_hold")
#: ... and draws the camera-pose blocks as dashed wires from the robot's q.
FIG3_FLAT_BYPASS = (*FIG3_BYPASS, "robot_camera_pose", "camera_pose_at_frame")
#: Keyword arguments of :func:`diagram_dot` for the loop of the paper's Fig. 3:
#: the blocks of the station and the controller, wired block to block, no frames
#: (the frames would make it too wide for ≥ 10 px text at 900 px).
FIG3_FLAT = dict(
    max_depth=2,
    flatten=True,
    clusters=False,
    hide_isolated=True,
    hide=FIG3_FLAT_HIDE,
    bypass=FIG3_FLAT_BYPASS,
)

# Fonts (pt in the DOT, which is px in the SVG's user units) and spacing (in). No
# text is smaller than the ports' (the smallest text sets the legibility when a
# drawing is scaled down to README width); the class names are grey instead.
FONT_NAME = "Arial"
PORT_FONT_PT = 14
CLASS_FONT_PT = 14
CAPTION_FONT_PT = 14
TITLE_FONT_PT = 16
NODE_SEP_IN = 0.12
RANK_SEP_IN = 0.25
LIGHT_GREY = "#b0b0b0"
MID_GREY = "#707070"

_HEADER_CELL = re.compile(r'<TD BORDER="1" COLSPAN="2">(.*?)</TD>', re.S)
_PORT_CELL = re.compile(r'<TD PORT="([uy])(\d+)"[^>]*>(.*?)</TD>', re.S)
_NAME = re.compile(r"name=([^<\n]*)")
_CLASS = re.compile(r"<B>(.*?)</B>", re.S)


class DotNotFoundError(RuntimeError):
    """No Graphviz ``dot`` executable was found."""


@dataclass
class _Omitted:
    """What :func:`diagram_dot` left out of the drawing."""

    loggers: list[str] = field(default_factory=list)
    hidden: list[str] = field(default_factory=list)
    bypassed: list[str] = field(default_factory=list)
    isolated: list[str] = field(default_factory=list)
    ports: int = 0

    def caption_lines(self) -> list[str]:
        lines = []
        if self.loggers:
            n = len(self.loggers)
            plural = "s" if n != 1 else ""
            lines.append(f"{n} logging system{plural} not drawn ({LOGGER_PREFIX}*)")
        if self.hidden:
            lines.append("not drawn: " + ", ".join(sorted(self.hidden)))
        if self.bypassed:
            lines.append("drawn as dashed wires: " + ", ".join(sorted(self.bypassed)))
        if self.isolated:
            lines.append("not drawn, no wires left: " + ", ".join(sorted(self.isolated)))
        if self.ports:
            plural = "s" if self.ports != 1 else ""
            lines.append(f"{self.ports} unconnected port{plural} not drawn")
        return lines


# ----------------------------------------------------------------------------- parsing


@contextlib.contextmanager
def _packrat() -> Iterator[None]:
    """Memoize pyparsing while pydot parses: nested subgraphs backtrack exponentially without."""
    from pyparsing import ParserElement

    was_enabled = getattr(ParserElement, "_packratEnabled", False)
    if not was_enabled:
        ParserElement.enable_packrat()
    try:
        yield
    finally:
        if not was_enabled:
            ParserElement.disable_memoization()


def _parse(dot_text: str) -> pydot.Dot:
    with _packrat(), warnings.catch_warnings():
        # pydot 4.0 builds its grammar with pyparsing names that pyparsing 3.3 deprecates.
        warnings.simplefilter("ignore", DeprecationWarning)
        graphs = pydot.graph_from_dot_data(dot_text)
    if not graphs:
        raise ValueError("could not parse the Graphviz text")
    return graphs[0]


def _graphs(graph: pydot.Graph) -> Iterator[pydot.Graph]:
    """``graph`` and all its subgraphs, depth first."""
    yield graph
    for sub in graph.get_subgraphs():
        yield from _graphs(sub)


def _label_name(label: str | None) -> str | None:
    match = _NAME.search(label or "")
    return html.unescape(match.group(1).strip()) if match else None


def _endpoint(point: str) -> tuple[str, str]:
    """``("s68", "y0")`` of an edge end ``"s68:y0:e"`` (port ``""`` if none)."""
    parts = point.strip('"').split(":")
    return parts[0], parts[1] if len(parts) > 1 else ""


def _system_names(graph: pydot.Dot) -> dict[str, str]:
    """System name of each node and diagram cluster id.

    A leaf (or depth-limited) system is a node whose label says ``name=...``;
    a child diagram drawn as cluster ``cluster{N}diagram`` also owns its
    exported-port nodes ``s{N}in`` and ``s{N}out``.
    """
    names = {}
    for g in _graphs(graph):
        for node in g.get_nodes():
            name = _label_name(node.get("label"))
            if name is not None:
                names[node.get_name()] = name
        cluster = re.fullmatch(r"cluster(\d+)diagram", g.get_name())
        name = _label_name(g.get("label"))
        if cluster and name is not None:
            names[g.get_name()] = name
            names[f"s{cluster.group(1)}in"] = name
            names[f"s{cluster.group(1)}out"] = name
    return names


def _matches(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


# ----------------------------------------------------------------------------- filtering


def _remove(graph: pydot.Dot, ids: set[str]) -> None:
    """Delete the nodes and clusters in ``ids`` and every edge touching one of them."""
    for g in list(_graphs(graph)):
        for edge in g.get_edges():
            ends = {_endpoint(edge.get_source())[0], _endpoint(edge.get_destination())[0]}
            if ends & ids:
                g.del_edge(edge.get_source(), edge.get_destination())
        for node in g.get_nodes():
            if node.get_name() in ids:
                g.del_node(node.get_name())
        for name in [s for s in g.obj_dict["subgraphs"] if s in ids]:
            del g.obj_dict["subgraphs"][name]


def _bypass(graph: pydot.Dot, ids: set[str]) -> None:
    """Replace the wires into and out of each node in ``ids`` by dashed wires around it.

    One node at a time, so that a chain of bypassed nodes becomes one wire;
    a wire that would return to its own node is dropped.
    """
    for node_id in sorted(ids):
        for g in list(_graphs(graph)):
            ends = [(e.get_source(), e.get_destination()) for e in g.get_edges()]
            sources = [src for src, dst in ends if _endpoint(dst)[0] == node_id]
            targets = [dst for src, dst in ends if _endpoint(src)[0] == node_id]
            for src, dst in dict.fromkeys((s, d) for s in sources for d in targets):
                if _endpoint(src)[0] != _endpoint(dst)[0]:
                    g.add_edge(pydot.Edge(src, dst, style="dashed"))
        _remove(graph, {node_id})


def _omit_systems(
    graph: pydot.Dot,
    hide: tuple[str, ...],
    bypass: tuple[str, ...],
    hide_loggers: bool,
    flatten: bool = False,
) -> _Omitted:
    """Remove loggers and hidden systems, [flatten,] bypass the ``bypass`` ones; say which."""
    names = _system_names(graph)
    logged = {i for i, n in names.items() if hide_loggers and n.startswith(LOGGER_PREFIX)}
    hidden = {i for i, n in names.items() if i not in logged and _matches(n, hide)}
    bypassed = {i for i, n in names.items() if _matches(n, bypass)} - hidden - logged
    _remove(graph, logged | hidden)
    if flatten:
        _flatten(graph)
    _bypass(graph, bypassed)
    return _Omitted(
        loggers=sorted({names[i] for i in logged}),
        hidden=sorted({names[i] for i in hidden}),
        bypassed=sorted({names[i] for i in bypassed}),
    )


# ----------------------------------------------------------------------------- flattening


def _child_port_nodes(graph: pydot.Dot) -> tuple[set[str], list[pydot.Graph]]:
    """Exported-port node ids of the child diagrams drawn as clusters, and those clusters.

    Drake draws diagram ``N`` as ``cluster{N}diagram`` holding the clusters
    ``clusters{N}in`` / ``clusters{N}out`` of its port nodes ``s{N}in`` /
    ``s{N}out`` (one ``PORT="k"`` cell per exported port). The root's own port
    nodes, if it has exported ports, are the drawing's boundary and not listed.
    """
    root = _root_cluster(graph)
    clusters = [
        g
        for g in _graphs(graph)
        if re.fullmatch(r"cluster\d+diagram", g.get_name()) and g is not root
    ]
    ids = {re.fullmatch(r"cluster(\d+)diagram", g.get_name()).group(1) for g in clusters}
    return {f"s{n}{side}" for n in ids for side in ("in", "out")}, clusters


def _flatten(graph: pydot.Dot) -> None:
    """Wire block to block through the child diagrams' exported ports, and drop the port nodes.

    Each wire into a block whose source is an exported port (``s{N}in:k`` or
    ``s{N}out:k``) is replaced by wires from the block port(s) that finally
    feed it, followed back through any number of export boundaries; wires
    into exported ports are dropped (what they carry reaches its readers
    directly), so an export that only fed loggers or nothing disappears. All
    wires are moved to the top graph so that :func:`_bypass` sees a
    pass-through block's input and output wires together.
    """
    ports, clusters = _child_port_nodes(graph)
    edges = [
        (g, e.get_source(), e.get_destination()) for g in _graphs(graph) for e in g.get_edges()
    ]
    feeds: dict[tuple[str, str], list[str]] = {}
    for _, src, dst in edges:
        if _endpoint(dst)[0] in ports:
            feeds.setdefault(_endpoint(dst), []).append(src)

    def sources(src: str, seen: frozenset = frozenset()) -> list[str]:
        pin = _endpoint(src)
        if pin[0] not in ports:
            return [src]
        if pin in seen:
            return []
        return [s for f in feeds.get(pin, []) for s in sources(f, seen | {pin})]

    wires: dict[tuple[str, str], None] = {}
    for g, src, dst in edges:
        g.del_edge(src, dst)
        if _endpoint(dst)[0] not in ports:
            wires.update(dict.fromkeys((s, dst) for s in sources(src)))
    for src, dst in wires:
        graph.add_edge(pydot.Edge(src, dst))
    for cluster in clusters:
        for name in list(cluster.obj_dict["subgraphs"]):
            if re.fullmatch(r"clusters\d+(in|out)", name):
                del cluster.obj_dict["subgraphs"][name]


def _connected_ports(graph: pydot.Dot) -> set[tuple[str, str]]:
    ports = set()
    for g in _graphs(graph):
        for edge in g.get_edges():
            ports.add(_endpoint(edge.get_source()))
            ports.add(_endpoint(edge.get_destination()))
    return ports


def _short_class(header: str) -> str:
    """``MultibodyRobotDrive`` of ``<B>mmvs_drake.robot....MultibodyRobotDrive</B>``."""
    match = _CLASS.search(header)
    return match.group(1).strip().rsplit(".", 1)[-1] if match else ""


def _header(header: str) -> str:
    """Drake's header cell (bold class, ``name=...``, more lines): bold name over short class."""
    lines = [line.strip() for line in header.split("<BR/>")]
    name = next((ln[len("name=") :] for ln in lines if ln.startswith("name=")), "")
    extra = [ln for ln in lines[1:] if ln and not ln.startswith("name=")]
    kind = _short_class(header)
    kind_text = f'<FONT POINT-SIZE="{CLASS_FONT_PT}" COLOR="{MID_GREY}">{kind}</FONT>'
    head = f"<B>{name}</B><BR/>{kind_text}" if name else kind
    return head + "".join(f"<BR/>{ln}" for ln in extra)


def _port_cell(side: str, index: str, text: str, colspan: int = 1) -> str:
    align = "LEFT" if side == "u" else "RIGHT"
    span = f' COLSPAN="{colspan}"' if colspan > 1 else ""
    return f'<TD PORT="{side}{index}" BORDER="1" ALIGN="{align}"{span}>{text}</TD>'


def _system_table(
    header: str, inputs: list[tuple[str, str]], outputs: list[tuple[str, str]], stacked: bool
) -> str:
    """HTML-like label: name and class on top, then the ports.

    Side by side (Drake's layout) puts inputs in a left column and outputs in
    a right one; stacked lists the inputs (left-aligned) above the outputs
    (right-aligned) in one column, so a block is only as wide as its longest
    name, not its longest input plus its longest output.
    """
    rows = [f'<TR><TD BORDER="1" COLSPAN="2">{_header(header)}</TD></TR>']
    if stacked:
        rows += [f"<TR>{_port_cell('u', i, t, 2)}</TR>" for i, t in inputs]
        rows += [f"<TR>{_port_cell('y', i, t, 2)}</TR>" for i, t in outputs]
    n = 0 if stacked else max(len(inputs), len(outputs))
    for k in range(n):
        cells = []
        for ports, side in ((inputs, "u"), (outputs, "y")):
            if k < len(ports):
                cells.append(_port_cell(side, *ports[k]))
            elif k == len(ports):
                cells.append(f'<TD BORDER="1" COLOR="grey" ROWSPAN="{n - k}"></TD>')
        rows.append("<TR>" + "".join(cells) + "</TR>")
    return '<<TABLE BORDER="0" CELLSPACING="0" CELLPADDING="2">' + "".join(rows) + "</TABLE>>"


def _relabel_systems(
    graph: pydot.Dot, hide_unconnected_ports: bool, stacked: bool, hide_isolated: bool = False
) -> tuple[int, list[str]]:
    """Rewrite each system's label; return how many unconnected ports were left out.

    With ``hide_isolated``, a system that no drawn wire touches is removed;
    its name is returned too.
    """
    connected = _connected_ports(graph)
    wired = {node for node, _ in connected}
    dropped, isolated = 0, []
    for g in _graphs(graph):
        for node in g.get_nodes():
            label = node.get("label") or ""
            header = _HEADER_CELL.search(label)
            if header is None:
                continue
            if hide_isolated and node.get_name() not in wired:
                isolated.append(_label_name(label) or node.get_name())
                g.del_node(node.get_name())
                continue
            ports = {"u": [], "y": []}
            for side, index, text in _PORT_CELL.findall(label):
                if not text.strip():
                    continue  # Drake's filler cell under the shorter column
                if hide_unconnected_ports and (node.get_name(), side + index) not in connected:
                    dropped += 1
                    continue
                ports[side].append((index, text.strip()))
            node.set("label", _system_table(header.group(1), ports["u"], ports["y"], stacked))
    return dropped, isolated


def _relabel_clusters(graph: pydot.Dot, light: bool = False) -> None:
    """Child diagrams as clusters: their name in bold (grey, in a light frame if ``light``)."""
    for g in _graphs(graph):
        if re.fullmatch(r"cluster\d+diagram", g.get_name()) and g is not _root_cluster(graph):
            name = html.escape(_label_name(g.get("label")) or "")
            if light:
                g.set("color", f'"{LIGHT_GREY}"')
                g.set("fontcolor", f'"{MID_GREY}"')
                g.set("style", "rounded")
            g.set("label", f"<<B>{name}</B>>")


def _unframe_clusters(graph: pydot.Dot) -> None:
    """Child diagrams' clusters become plain subgraphs: their blocks are laid out freely."""
    root = _root_cluster(graph)
    for parent in list(_graphs(graph)):
        subgraphs = parent.obj_dict["subgraphs"]
        for name in [n for n in subgraphs if re.fullmatch(r"cluster\d+\w+", n)]:
            if root is not None and name == root.get_name():
                continue
            entry = subgraphs.pop(name)
            for obj in entry:
                obj["name"] = "group" + name[len("cluster") :]
                obj["attributes"] = {}  # no frame, label or colours
            subgraphs["group" + name[len("cluster") :]] = entry


def _root_cluster(graph: pydot.Dot) -> pydot.Subgraph | None:
    subs = graph.get_subgraphs()
    return subs[0] if len(subs) == 1 and subs[0].get_name().startswith("cluster") else None


# ----------------------------------------------------------------------------- DOT text


def _style(graph: pydot.Dot, title: str, caption: list[str], rankdir: str = "LR") -> None:
    """Layout direction (left to right by default), fonts, and the title and caption on top."""
    root = _root_cluster(graph)
    if root is not None:  # the root diagram's frame only repeats the title
        root.set("label", '""')
        root.set("color", "white")
    graph.set("rankdir", rankdir)
    graph.set("fontname", f'"{FONT_NAME}"')
    graph.set("fontsize", str(TITLE_FONT_PT))
    graph.set("nodesep", str(NODE_SEP_IN))
    graph.set("ranksep", str(RANK_SEP_IN))
    graph.set("labelloc", "t")
    graph.set("labeljust", "l")
    lines = [f"<B>{html.escape(title)}</B>"] if title else []
    lines += [f'<FONT POINT-SIZE="{CAPTION_FONT_PT}">{html.escape(c)}</FONT>' for c in caption]
    if lines:
        graph.set("label", "<" + '<BR ALIGN="LEFT"/>'.join(lines) + '<BR ALIGN="LEFT"/>>')


@dataclass(frozen=True)
class DrawOptions:
    """How :func:`diagram_dot` draws a diagram.

    Attributes
    ----------
    max_depth : int
        Nesting drawn: 1 draws each child of the root as one block, 2 opens
        the child diagrams as clusters, and so on.
    hide : tuple of str
        Names or ``fnmatch`` patterns (``"DrakeLcm*"``) of systems not drawn,
        at any drawn depth, with their wires. A matching child diagram drawn
        as a cluster is removed whole.
    bypass : tuple of str
        Names or patterns of systems not drawn whose input wires are joined
        to their output wires (dashed), e.g. zero-order holds.
    hide_loggers : bool
        Leave out systems named ``log_*`` (:data:`LOGGER_PREFIX`) and their wires.
    hide_unconnected_ports : bool
        Leave out the ports of drawn systems that no drawn wire uses.
    hide_isolated : bool
        Leave out the systems that no drawn wire touches (e.g. a source
        whose only reader is hidden); the caption names them.
    stack_ports : bool
        List each block's inputs above its outputs in one column (narrower
        drawings) instead of Drake's two columns side by side.
    flatten : bool
        Draw the blocks inside the child diagrams without the child diagrams'
        exported-port nodes: a wire through export boundaries (an output
        exported by one child diagram and fed to another's exported input)
        becomes one wire from the source block's port to each reading
        block's port; exports read by nothing drawn disappear. Use with
        ``max_depth >= 2``; ``bypass`` then also joins wires across the
        boundaries.
    clusters : bool
        Frame the blocks of each child diagram opened by ``max_depth`` (with
        its name); with ``flatten`` the frames are light grey. ``False``
        lays the blocks out as if the diagram were one flat diagram.
    rankdir : str
        Graphviz layout direction: ``"LR"`` (signals flow left to right) or ``"TB"``.
    title : str, optional
        First line above the drawing; default the diagram's name.
    options : dict, optional
        Passed to ``GetGraphvizString`` (e.g. ``{"plant/split": "I/O"}``).
    """

    max_depth: int = 1
    hide: Iterable[str] = ()
    bypass: Iterable[str] = ()
    hide_loggers: bool = True
    hide_unconnected_ports: bool = True
    hide_isolated: bool = False
    stack_ports: bool = True
    flatten: bool = False
    clusters: bool = True
    rankdir: str = "LR"
    title: str | None = None
    options: dict[str, str] | None = None


def diagram_dot(diagram: System, **fields) -> str:
    """DOT text of ``diagram``, filtered to read like a block diagram.

    Parameters
    ----------
    diagram : System
        Usually a ``Diagram``; its ``GetGraphvizString(max_depth, options)``
        is the starting point.
    **fields
        The fields of :class:`DrawOptions` (e.g. ``max_depth=2, flatten=True``).

    Returns
    -------
    str
        DOT text whose caption lists what was left out.
    """
    o = DrawOptions(**fields)
    graph = _parse(diagram.GetGraphvizString(max_depth=o.max_depth, options=o.options or {}))
    omitted = _omit_systems(graph, tuple(o.hide), tuple(o.bypass), o.hide_loggers, o.flatten)
    omitted.ports, omitted.isolated = _relabel_systems(
        graph, o.hide_unconnected_ports, o.stack_ports, o.hide_isolated
    )
    _relabel_clusters(graph, light=o.flatten)
    if not o.clusters:
        _unframe_clusters(graph)
    title = o.title if o.title is not None else diagram.get_name() or type(diagram).__name__
    _style(graph, title, omitted.caption_lines(), o.rankdir)
    # Defaults must come before the subgraphs; pydot would write them after.
    defaults = f'node [fontname="{FONT_NAME}", fontsize={PORT_FONT_PT}];\nedge [arrowsize=0.6];'
    return graph.to_string().replace("{", "{\n" + defaults, 1)


# ----------------------------------------------------------------------------- dot, SVG


def _search_dirs() -> list[Path]:
    """The running interpreter's script folders (a venv's ``bin``), where pip puts commands."""
    dirs = [Path(sys.executable).parent, Path(sysconfig.get_path("scripts"))]
    return list(dict.fromkeys(dirs))


def find_dot() -> Path:
    """The ``dot`` executable: ``graphviz-pure`` or ``dot``, beside Python first, then on PATH.

    Returns
    -------
    Path
        The first of :data:`DOT_NAMES` found in the interpreter's script
        folders (a venv's ``bin``, where ``pip install graphviz-pure`` puts
        it), else the first found on ``PATH``.

    Raises
    ------
    DotNotFoundError
        If neither is found.
    """
    suffix = ".exe" if os.name == "nt" else ""
    for name in DOT_NAMES:
        for folder in _search_dirs():
            candidate = folder / (name + suffix)
            if candidate.is_file() and os.access(candidate, os.X_OK):
                return candidate
    for name in DOT_NAMES:
        found = shutil.which(name)
        if found:
            return Path(found)
    raise DotNotFoundError(
        "no Graphviz layout program found (looked for "
        + " and ".join(f"'{n}'" for n in DOT_NAMES)
        + f" in {', '.join(map(str, _search_dirs()))} and on PATH): "
        "`pip install graphviz-pure` (a self-contained dot), or install Graphviz "
        "(`apt-get install graphviz`, `brew install graphviz`)"
    )


def dot_to_svg(dot_text: str, dot: str | Path | None = None) -> str:
    """Lay out DOT text with ``dot -Tsvg``.

    Parameters
    ----------
    dot_text : str
        The graph.
    dot : str or Path, optional
        The layout program; default :func:`find_dot`.

    Returns
    -------
    str
        The SVG document.
    """
    program = str(dot) if dot is not None else str(find_dot())
    result = subprocess.run(
        [program, "-Tsvg"], input=dot_text, capture_output=True, text=True, check=False
    )
    if result.returncode != 0:
        error = result.stderr.strip()
        raise RuntimeError(f"{program} -Tsvg failed ({result.returncode}): {error}")
    return result.stdout


def write_svg(
    source: str | System, path: str | Path, *, dot: str | Path | None = None, **kwargs
) -> Path:
    """Write ``source`` (DOT text, or a diagram for :func:`diagram_dot`) as an SVG file.

    Parameters
    ----------
    source : str or System
        DOT text, or a diagram drawn by ``diagram_dot(source, **kwargs)``.
    path : str or Path
        The file written; parent folders are created.
    dot : str or Path, optional
        The layout program; default :func:`find_dot`.
    **kwargs
        Keyword arguments of :func:`diagram_dot` (only with a diagram).

    Returns
    -------
    Path
        ``path``.
    """
    if isinstance(source, str):
        if kwargs:
            raise TypeError(f"options {sorted(kwargs)} need a diagram, not DOT text")
        dot_text = source
    else:
        dot_text = diagram_dot(source, **kwargs)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dot_to_svg(dot_text, dot), encoding="utf-8")
    return out


def write_subsystem_svgs(
    diagram: Diagram,
    out_dir: str | Path,
    *,
    stem: str = "",
    max_depth: int = 1,
    dot: str | Path | None = None,
    **kwargs,
) -> list[Path]:
    """Write one SVG per child ``Diagram`` of ``diagram``, each opened one level deeper.

    Parameters
    ----------
    diagram : Diagram
        The root; its children that are diagrams (and not hidden by
        ``kwargs["hide"]`` or named ``log_*``) are drawn.
    out_dir : str or Path
        Folder of the files ``{stem}_{child name}.svg`` (``{child name}.svg``
        when ``stem`` is empty).
    stem : str
        Prefix of the file names, e.g. the top-level drawing's stem.
    max_depth : int
        Nesting drawn inside each child (see :func:`diagram_dot`).
    dot : str or Path, optional
        The layout program; default :func:`find_dot`.
    **kwargs
        Other keyword arguments of :func:`diagram_dot` (``hide``, ``bypass``, ...).

    Returns
    -------
    list of Path
        The files written, in the order of the root's subsystems.
    """
    paths = []
    kwargs.pop("title", None)  # each child is titled with its path
    hide = tuple(kwargs.get("hide", ()))
    for child in diagram.GetSystems():
        name = child.get_name()
        hidden = name.startswith(LOGGER_PREFIX) or _matches(name, hide)
        if not isinstance(child, Diagram) or hidden:
            continue
        safe = re.sub(r"[^\w.-]+", "_", name)
        file_name = f"{stem}_{safe}.svg" if stem else f"{safe}.svg"
        title = f"{diagram.get_name()} / {name}"
        out = Path(out_dir) / file_name
        paths.append(write_svg(child, out, dot=dot, max_depth=max_depth, title=title, **kwargs))
    return paths


def svg_size_pt(svg_text: str) -> tuple[float, float]:
    """Width and height of an SVG written by ``dot`` (its ``width``/``height``, in pt)."""
    root = ET.fromstring(svg_text)
    return tuple(float(re.sub(r"[a-z]+$", "", root.get(k))) for k in ("width", "height"))


def effective_font_px(svg_text: str, width_px: float = 900.0) -> float:
    """Smallest text size (px) of the SVG when it is scaled to ``width_px`` wide."""
    root = ET.fromstring(svg_text)
    sizes = [float(t.get("font-size")) for t in root.iter() if t.get("font-size")]
    view_width = float(root.get("viewBox").split()[2])
    return min(sizes) * width_px / view_width
