"""Where a controller's inputs come from: a walk of a built diagram's connections.

A controller must read the station's sensors only (docs/controllers.md). Port names do
not prove it: a wire can carry the truth under a sensor's name. :func:`truth_leaks` walks
the built diagram upstream from every input of the controller, port by port, through
every subsystem, exported input and exported output, and stops at the systems that model
a sensor (the station's :attr:`~mmvs_drake.scenarios.station.Station.sensors`: the camera,
the laser, the odometry, which read the world as a sensor does). A chain that reaches a
source of ground truth without passing through a sensor is a leak: the station's truth
ports (``TRUTH_PORTS``: q_true, v_true, X_WC, features_true_px, the target's ports, the
query object), the target's motion and the robot's plant (its state).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import Diagram, System

from mmvs_drake.control.interface import TRUTH_PORTS


@dataclass(frozen=True)
class Leak:
    """A controller input fed from the truth: the input, and the chain of ports upstream
    from it to the source (system path names and port names)."""

    input_port: str
    chain: tuple[str, ...]

    def __str__(self) -> str:
        return f"{self.input_port} <- " + " <- ".join(self.chain)


def _parents(root: Diagram) -> dict[str, Diagram]:
    """Each subsystem's enclosing diagram, by the subsystem's path name."""
    parents, stack = {}, [root]
    while stack:
        diagram = stack.pop()
        for child in diagram.GetSystems():
            parents[child.GetSystemPathname()] = diagram
            if isinstance(child, Diagram):
                stack.append(child)
    return parents


def _leaf_output(system: System, index) -> tuple[System, int]:
    """The leaf system and port that an output port of ``system`` is, through exports."""
    while isinstance(system, Diagram):
        system, index = system.get_output_port_locator(index)
    return system, int(index)


def _port_name(system: System, index: int, output: bool) -> str:
    port = system.get_output_port(index) if output else system.get_input_port(index)
    return f"{system.GetSystemPathname()}:{port.get_name()}"


def truth_sources(station: Diagram) -> set[tuple[str, int]]:
    """The leaf output ports of ground truth in ``station``: those its truth ports export,
    every output of the target's motion and of the robot's plant."""
    sources = set()
    for name in TRUTH_PORTS:
        if station.HasOutputPort(name):
            leaf, index = _leaf_output(station, station.GetOutputPort(name).get_index())
            sources.add((leaf.GetSystemPathname(), index))
    for system in _truth_systems(station):
        for i in range(system.num_output_ports()):
            sources.add((system.GetSystemPathname(), i))
    return sources


def _truth_systems(station: Diagram) -> list[System]:
    """The target's motion and the robot's plant (multibody or reduced), as the station
    names them."""
    found = []
    for name in ("target_motion", "robot_plant", "robot_reduced"):
        if station.HasSubsystemNamed(name):
            found.append(station.GetSubsystemByName(name))
    return found


def truth_leaks(diagram: Diagram, controller: System, station) -> list[Leak]:
    """Every chain by which an input of ``controller`` is fed from the truth of ``station``
    without passing through one of its sensors (module docstring); [] when none.

    ``diagram`` is the built root diagram holding both.
    """
    parents = _parents(diagram)
    sensors = {s.GetSystemPathname() for s in station.sensors}
    truth = truth_sources(station)
    leaks = []
    for i in range(controller.num_input_ports()):
        start = _port_name(controller, i, output=False)
        leaks += [
            Leak(start, chain)
            for chain in _walk_input(controller, i, parents, sensors, truth, (), set())
        ]
    return leaks


def _walk_input(system, index, parents, sensors, truth, chain, seen):
    """The chains to truth upstream of input ``index`` of ``system``."""
    key = ("in", system.GetSystemPathname(), int(index))
    if key in seen:
        return []
    seen.add(key)
    parent = parents.get(system.GetSystemPathname())
    if parent is None:  # an input of the root diagram: nothing upstream
        return []
    source = parent.connection_map().get((system, _input_index(system, index)))
    if source is None:  # exported: continue at the parent's input
        for j in range(parent.num_input_ports()):
            for sys, idx in parent.GetInputPortLocators(parent.get_input_port(j).get_index()):
                if sys.GetSystemPathname() == system.GetSystemPathname() and int(idx) == index:
                    return _walk_input(parent, j, parents, sensors, truth, chain, seen)
        return []
    leaf, out = _leaf_output(*source)
    here = (*chain, _port_name(leaf, out, output=True))
    name = leaf.GetSystemPathname()
    if name in sensors:
        return []
    if (name, out) in truth:
        return [here]
    found = []
    for k in range(leaf.num_input_ports()):
        found += _walk_input(leaf, k, parents, sensors, truth, here, seen)
    return found


def _input_index(system: System, index: int):
    return system.get_input_port(index).get_index()
