"""SVG drawings of Drake diagrams, laid out by Graphviz's ``dot``.

- :func:`drake_dot`: Drake's own ``GetGraphvizString`` (``max_depth``, per-system
  ``options`` such as ``{"plant/split": "I/O"}``) with its wires in a fixed order: Drake
  lists them in the order of the ports' addresses in memory, which changes from one
  process to the next, and ``dot``'s layout with it.
- :func:`loop_dot`: the blocks inside the root's child diagrams, wired block to block
  through the exported ports, some left out or drawn as dashed wires: the README's
  picture of the paper's Fig. 3 (:data:`FIG3`). Drake's options cannot leave a block
  out, so this one is drawn from the diagram's ``connection_map`` and port locators.
"""

from __future__ import annotations

import fnmatch
import html
import itertools
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from collections.abc import Iterable
from pathlib import Path

from pydrake.systems.framework import Diagram, InputPortIndex, OutputPortIndex, System

#: Systems whose name starts with this log signals (``log_signals`` and its multiplexer).
LOGGER_PREFIX = "log_"
#: Executables tried by :func:`find_dot`, in order.
DOT_NAMES = ("graphviz-pure", "dot")
#: :func:`loop_dot`'s arguments for the loop of Fig. 3: the blocks of the root's child
#: diagrams; the plants, the scene graph, the true features (for judging) and constant
#: or geometry plumbing left out;
#: holds, the camera's pose (a function of q), the odometry and the station's safety
#: filter (no blocks of the paper's loop) drawn as dashed wires. Patterns match a
#: system's name or its class name, so that renaming a subsystem changes nothing.
FIG3 = dict(
    max_depth=2,
    hide=(
        "MultibodyPlant", "SceneGraph", "ConstantVectorSource", "SharedPointerSystem",
        "MeshcatVisualizer", "MultibodyPositionToGeometryPose",
        "TrueFeatures", "TrueTagPoses",  # the ground truth, for judging: not in Fig. 3
    ),
    bypass=(
        "ZeroOrderHold", "CameraPoseFromQ", "_OdometryCameraPose", "Odometry", "SafetyFilter",
    ),
)  # fmt: skip

#: Drawn by Drake as two nodes, inputs and outputs (its ``split`` option): the plant's
#: loop through the scene graph would otherwise knot the drawing of the station.
SPLIT = ("MultibodyPlant",)

#: Every drawing's font (``dot -Nfontname=...``): ``graphviz-pure`` measures it right in
#: bold too, where Drake's default Times spills its bold class names over their cells.
FONT_NAME = "Arial"
FONT_PT = 14  # the smallest text: ≥ 10 px when the loop is scaled to README width
TITLE_PT = 16
GREY = "#707070"

_EDGE_LINE = re.compile(r"[\w:]+ -> ")
#: The system ids in Drake's DOT names: ``digraph _7``, ``subgraph cluster7diagram``,
#: ``clusters7in``, nodes and edge ends ``s7``, ``s7in:0:e``.
_DOT_ID = re.compile(
    r"(?<![\w])(_|clusters|cluster|s)(\d+)(?=diagram|subsystems|in\b|out\b|[\s:\[{;]|$)"
)
_ID_LINE = re.compile(r"\s*(digraph |subgraph |s\d)")

Wire = tuple[int, int, int, int]  # (source block, output port, reading block, input port)


class DotNotFoundError(RuntimeError):
    """No Graphviz ``dot`` executable was found."""


def drake_dot(system: System, max_depth: int = 1, options: dict[str, str] | None = None) -> str:
    """Drake's ``GetGraphvizString(max_depth, options)``, its system ids renumbered in the
    order they first appear and each run of wires sorted.

    The same drawing for the same diagram, whatever was built before it in the process
    (Drake's ids count every system made), so a block added elsewhere leaves it unchanged.
    """
    text = system.GetGraphvizString(max_depth=max_depth, options=options or {})
    numbers: dict[str, str] = {}

    def renumber(match: re.Match) -> str:
        return match.group(1) + numbers.setdefault(match.group(2), str(len(numbers) + 1))

    lines = [
        _DOT_ID.sub(renumber, line) if _ID_LINE.match(line) else line for line in text.splitlines()
    ]
    runs = itertools.groupby(lines, key=lambda line: bool(_EDGE_LINE.match(line)))
    return "\n".join(ln for edges, run in runs for ln in (sorted(run) if edges else run)) + "\n"


def _blocks(diagram: Diagram, depth: int) -> list[System]:
    """The systems drawn as blocks: ``diagram``'s children, child diagrams opened to ``depth``."""
    blocks = []
    for child in diagram.GetSystems():
        opened = isinstance(child, Diagram) and depth > 1
        blocks += _blocks(child, depth - 1) if opened else [child]
    return blocks


def _wires(diagram: Diagram, blocks: list[System]) -> list[Wire]:
    """Every wire between two blocks, followed through the exported ports of opened diagrams."""
    index = {b.GetSystemPathname(): k for k, b in enumerate(blocks)}

    def source(system: System, y: int) -> tuple[int, int]:
        while system.GetSystemPathname() not in index:  # an opened diagram's export
            system, y = system.get_output_port_locator(OutputPortIndex(y))
        return index[system.GetSystemPathname()], int(y)

    def readers(system: System, u: int) -> list[tuple[int, int]]:
        if system.GetSystemPathname() in index:
            return [(index[system.GetSystemPathname()], u)]
        locators = system.GetInputPortLocators(InputPortIndex(u))
        return [r for sub, i in locators for r in readers(sub, int(i))]

    def visit(parent: Diagram) -> list[Wire]:
        wires = [
            (*source(src, int(y)), *reader)
            for (dst, u), (src, y) in parent.connection_map().items()
            for reader in readers(dst, int(u))
        ]
        for child in parent.GetSystems():
            if isinstance(child, Diagram) and child.GetSystemPathname() not in index:
                wires += visit(child)
        return wires

    return sorted(set(visit(diagram)))


def _matches(system: System, patterns: Iterable[str]) -> bool:
    names = (system.get_name(), type(system).__name__)
    return any(fnmatch.fnmatchcase(n, p) for n in names for p in patterns)


def _bypass(wires: dict[Wire, bool], block: int) -> bool:
    """Join the wires into ``block`` to its wires out, dashed (``True``); any made?"""
    into = [w for w in wires if w[2] == block]
    out = [w for w in wires if w[0] == block]
    for w in into + out:
        del wires[w]
    joined = [(a[0], a[1], b[2], b[3]) for a in into for b in out if a[0] != b[2]]
    wires.update(dict.fromkeys(joined, True))
    return bool(joined)


def _label(block: System, inputs: list[int], outputs: list[int]) -> str:
    """Bold name over grey class name, then the inputs (left) above the outputs (right)."""
    kind = type(block).__name__.split("_[")[0]
    rows = [
        f'<TR><TD BORDER="1"><B>{html.escape(block.get_name())}</B><BR/>'
        f'<FONT COLOR="{GREY}">{html.escape(kind)}</FONT></TD></TR>'
    ]
    for side, ports, align in (("u", inputs, "LEFT"), ("y", outputs, "RIGHT")):
        for i in ports:
            port = block.get_input_port(i) if side == "u" else block.get_output_port(i)
            name = html.escape(port.get_name())
            rows.append(f'<TR><TD PORT="{side}{i}" BORDER="1" ALIGN="{align}">{name}</TD></TR>')
    return '<<TABLE BORDER="0" CELLSPACING="0" CELLPADDING="2">' + "".join(rows) + "</TABLE>>"


def _caption(blocks, logged, hidden, dashed, drawn, used_ports) -> list[str]:
    """What :func:`loop_dot` left out, by the indices of the blocks."""

    def names(ks) -> str:
        return ", ".join(sorted(blocks[k].get_name() for k in ks))

    unused = sum(blocks[k].num_input_ports() + blocks[k].num_output_ports() for k in drawn)
    unused -= used_ports
    isolated = set(range(len(blocks))) - set(drawn) - logged - hidden
    caption = [f"{len(logged)} logging system{'s' * (len(logged) != 1)} not drawn (log_*)"]
    caption += [f"not drawn: {names(hidden - dashed)}"] if hidden - dashed else []
    caption += [f"drawn as dashed wires: {names(dashed)}"] if dashed else []
    caption += [f"not drawn, no wires left: {names(isolated)}"] if isolated else []
    return [*caption, f"{unused} unconnected port{'s' * (unused != 1)} not drawn"]


def loop_dot(
    diagram: Diagram,
    max_depth: int = 2,
    hide: Iterable[str] = (),
    bypass: Iterable[str] = (),
) -> str:
    """DOT text of ``diagram``'s blocks to ``max_depth``, wired block to block.

    Parameters
    ----------
    diagram : Diagram
        The root.
    max_depth : int
        1 draws the root's children as blocks, 2 the blocks inside its child diagrams...
    hide : iterable of str
        ``fnmatch`` patterns of the names or class names of blocks not drawn, with their
        wires; blocks named ``log_*`` (:data:`LOGGER_PREFIX`) are never drawn.
    bypass : iterable of str
        Patterns of blocks not drawn whose input wires are joined to their output wires,
        dashed (a chain of them becomes one wire).

    Returns
    -------
    str
        DOT text: only the ports that a drawn wire uses, no block without a wire; the
        diagram's name over a caption of what was left out. Same diagram, same text.
    """
    blocks = _blocks(diagram, max_depth)
    logged = {k for k, b in enumerate(blocks) if b.get_name().startswith(LOGGER_PREFIX)}
    hidden = {k for k, b in enumerate(blocks) if _matches(b, hide)} - logged
    wires = dict.fromkeys(
        (w for w in _wires(diagram, blocks) if not {w[0], w[2]} & (logged | hidden)), False
    )
    dashed = set()
    for k, block in enumerate(blocks):
        if k not in logged | hidden and _matches(block, bypass):
            hidden.add(k)
            dashed.update([k] if _bypass(wires, k) else [])
    ports = {(w[0], "y", w[1]) for w in wires} | {(w[2], "u", w[3]) for w in wires}
    drawn = sorted({k for k, _, _ in ports})
    caption = _caption(blocks, logged, hidden, dashed, drawn, len(ports))
    text = [
        f"<B>{html.escape(diagram.get_name() or type(diagram).__name__)}</B>",
        *map(html.escape, caption),
    ]
    left = '<BR ALIGN="LEFT"/>'
    lines = [
        "digraph loop {",
        f"rankdir=LR; nodesep=0.12; ranksep=0.25; fontsize={TITLE_PT};",
        f"labelloc=t; labeljust=l; label=<{left.join(text)}{left}>;",
        f"node [shape=none, fontsize={FONT_PT}]; edge [arrowsize=0.6];",
    ]
    for k in drawn:
        inputs = sorted(i for b, side, i in ports if b == k and side == "u")
        outputs = sorted(i for b, side, i in ports if b == k and side == "y")
        lines.append(f"b{k} [label={_label(blocks[k], inputs, outputs)}];")
    for (src, y, dst, u), is_dashed in sorted(wires.items()):
        style = " [style=dashed]" if is_dashed else ""
        lines.append(f"b{src}:y{y}:e -> b{dst}:u{u}:w{style};")
    return "\n".join([*lines, "}"]) + "\n"


def _search_dirs() -> list[Path]:
    """The running interpreter's script folders (a venv's ``bin``), where pip puts commands."""
    return list(dict.fromkeys([Path(sys.executable).parent, Path(sysconfig.get_path("scripts"))]))


def find_dot() -> Path:
    """The first of :data:`DOT_NAMES` found beside the interpreter (where ``pip install
    graphviz-pure`` puts it) or on ``PATH``; :class:`DotNotFoundError` if none is."""
    folders = os.pathsep.join([*map(str, _search_dirs()), os.environ.get("PATH", "")])
    for name in DOT_NAMES:
        if found := shutil.which(name, path=folders):
            return Path(found)
    raise DotNotFoundError(
        f"no Graphviz layout program found (looked for {' and '.join(DOT_NAMES)} in "
        f"{', '.join(map(str, _search_dirs()))} and on PATH): `pip install graphviz-pure` "
        "(a self-contained dot), or install Graphviz (`apt-get install graphviz`)"
    )


def write_svg(dot_text: str, path: str | Path) -> Path:
    """Lays ``dot_text`` out with :func:`find_dot` into the SVG file ``path`` (its folder
    made), in :data:`FONT_NAME` where the text sets no font; returns ``path``."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fonts = [f"-{kind}fontname={FONT_NAME}" for kind in "GNE"]
    command = [str(find_dot()), "-Tsvg", *fonts, f"-o{out}"]
    result = subprocess.run(command, input=dot_text, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"{command[0]} -Tsvg failed ({result.returncode}): {result.stderr}")
    return out


def write_diagram_svgs(diagram: Diagram, path: str | Path) -> list[Path]:
    """``mmvs diagram``'s drawings: the loop of Fig. 3 at ``path``, Drake's drawing of the root
    at ``{stem}_root.svg`` and of each child diagram at ``{stem}_{name}.svg``."""
    out = Path(path)
    paths = [write_svg(loop_dot(diagram, **FIG3), out)]
    paths.append(write_svg(drake_dot(diagram), out.with_name(f"{out.stem}_root.svg")))
    for child in diagram.GetSystems():
        if isinstance(child, Diagram) and not child.get_name().startswith(LOGGER_PREFIX):
            split = {
                f"{s.get_name()}/split": "I/O" for s in child.GetSystems() if _matches(s, SPLIT)
            }
            name = re.sub(r"[^\w.-]+", "_", child.get_name())
            svg = out.with_name(f"{out.stem}_{name}.svg")
            paths.append(write_svg(drake_dot(child, options=split), svg))
    return paths
