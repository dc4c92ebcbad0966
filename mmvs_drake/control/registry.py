"""The controller registry: each kinematic law with each compensator, by name.

A controller is a primary law of the kinematic controller
(``kinematic.law``, :data:`~mmvs_drake.control.kinematic_controller.LAWS`) cascaded
with a mode of the dynamic compensator (``adaptive.mode``,
:data:`~mmvs_drake.control.adaptive_compensator.MODES`), named ``LAW+MODE``:

================================ ===========================================================
``paper+adaptive``               eq. (9) and the adaptive compensator: the paper's controller
``paper+fixed``, ``paper+none``  eq. (9) with χ̂(0) kept, or no compensation (v_ref = v_c)
``no_feedforward+…``             eq. (9) without the target-velocity term J_o ʷṗ̂
``ibvs+…``                       classic IBVS, J# K ξ̃ on the whole body: no tanh, no feed-forward
================================ ===========================================================

``adaptive``, ``fixed`` and ``none`` remain the names of ``paper+adaptive``,
``paper+fixed`` and ``paper+none`` (``mmvs run --controller none``). A controller is
applied to a scenario as two ``--set`` overrides (:meth:`Controller.overrides`), so
every law keeps the scenario's null-space objectives, velocity bound, search and stops.
"""

from __future__ import annotations

from dataclasses import dataclass

from mmvs_drake.control.adaptive_compensator import MODES
from mmvs_drake.control.kinematic_controller import LAWS

_LAW_TEXT = {
    "paper": "eq. (9)",
    "no_feedforward": "eq. (9) without the target-velocity term J_o p_dot",
    "ibvs": "classic IBVS J# K xi~ (no tanh, no feed-forward)",
}
_MODE_TEXT = {
    "adaptive": "adaptive compensation",
    "fixed": "fixed (initial) parameters",
    "none": "no compensation",
}


@dataclass(frozen=True)
class Controller:
    """One entry of the registry: a kinematic law and a compensator mode."""

    name: str
    law: str
    mode: str

    @property
    def description(self) -> str:
        return f"{_LAW_TEXT[self.law]}, {_MODE_TEXT[self.mode]}"

    def overrides(self) -> list[str]:
        """The scenario overrides that select this controller."""
        return [f"kinematic.law={self.law}", f"adaptive.mode={self.mode}"]


#: Every controller, by name (``LAW+MODE``), the paper's first.
CONTROLLERS = {
    f"{law}+{mode}": Controller(f"{law}+{mode}", law, mode) for law in LAWS for mode in MODES
}
#: The older names: a compensator mode alone is the paper's law with it.
ALIASES = {mode: f"paper+{mode}" for mode in MODES}


def controller_names(aliases: bool = True) -> list[str]:
    """The registry's names (and, with ``aliases``, the mode-only names)."""
    return [*CONTROLLERS, *(ALIASES if aliases else ())]


def get_controller(name: str) -> Controller:
    """The controller named ``name`` (or an alias).

    Raises
    ------
    ValueError
        An unknown name, listing the known ones.
    """
    key = ALIASES.get(name, name)
    if key not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(controller_names())}")
    return CONTROLLERS[key]
