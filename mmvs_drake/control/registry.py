"""Finding a controller by name: the shipped ones, installed plugins, or ``module:attribute``.

A controller is named in a scenario (``controller: !NAME {…}``), on the command line
(``mmvs run … --controller NAME``) or in a campaign (``--controllers A,B``) by one of:

- a shipped controller: :data:`BUILTIN` (``paper``, ``no_feedforward``, ``ibvs``, ``pbvs``);
- a controller an installed package registers in the entry-point group
  :data:`ENTRY_POINT_GROUP` (``mmvs_drake.controllers``), by its entry point's name;
- ``module:attribute``, a :class:`~mmvs_drake.control.interface.Controller` subclass in
  any importable module (``examples.proportional_controller:ProportionalController``).

``NAME+VARIANT`` picks one of the controller's named presets
(:attr:`~mmvs_drake.control.interface.Controller.variants`): ``paper+fixed`` is the paper's
law with the compensator's parameters frozen. ``adaptive``, ``fixed`` and ``none`` alone
are aliases of ``paper+adaptive``, ``paper+fixed`` and ``paper+none``.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from mmvs_drake.control.interface import Controller
from mmvs_drake.control.pbvs import PbvsController
from mmvs_drake.control.visual_servo import (
    IbvsController,
    NoFeedforwardController,
    PaperController,
)

#: The shipped controllers, by name, the paper's first.
BUILTIN: dict[str, type[Controller]] = {
    "paper": PaperController,
    "no_feedforward": NoFeedforwardController,
    "ibvs": IbvsController,
    "pbvs": PbvsController,
}
#: The entry-point group in which an installed package registers its controllers.
ENTRY_POINT_GROUP = "mmvs_drake.controllers"
#: Aliases: a compensator mode alone names the paper's law with it.
ALIASES = {mode: f"paper+{mode}" for mode in PaperController.variants}
#: The controller of a scenario that names none.
DEFAULT_CONTROLLER = "paper"


def split_choice(text: str) -> tuple[str, str]:
    """``("paper", "fixed")`` of ``"paper+fixed"``, ``(name, "")`` of a plain name; an
    alias (``fixed``) is first replaced by its name (``paper+fixed``)."""
    text = ALIASES.get(text.strip(), text.strip())
    name, _, variant = text.partition("+")
    return name.strip(), variant.strip()


def _entry_point_controllers() -> dict:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _import_attribute(name: str) -> object:
    module_name, _, attribute = name.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(
            f"controller {name!r}: cannot import the module {module_name!r} ({err}); put its "
            "folder on PYTHONPATH or install its package"
        ) from None
    try:
        return getattr(module, attribute)
    except AttributeError:
        raise ValueError(
            f"controller {name!r}: the module {module_name!r} has no attribute {attribute!r}"
        ) from None


def controller_class(name: str) -> type[Controller]:
    """The controller class of ``name`` (a plain name, without ``+VARIANT``).

    Raises
    ------
    ValueError
        An unknown name (listing the known ones), a module that does not import, or an
        attribute that is not a :class:`~mmvs_drake.control.interface.Controller` subclass.
    """
    if name in BUILTIN:
        cls = BUILTIN[name]
    elif ":" in name:
        cls = _import_attribute(name)
    else:
        plugins = _entry_point_controllers()
        if name not in plugins:
            known = ", ".join([*BUILTIN, *plugins])
            raise ValueError(
                f"unknown controller {name!r}; known: {known}, or module:attribute for a "
                "controller of your own (docs/controllers.md)"
            )
        try:
            cls = plugins[name].load()
        except Exception as err:  # a plugin that fails to import: say which and why
            raise ValueError(
                f"controller {name!r} (entry point {plugins[name].value}): {err}"
            ) from None
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ValueError(
            f"controller {name!r} is {cls!r}, not a subclass of "
            "mmvs_drake.control.interface.Controller"
        )
    return cls


def variant_layer(name: str, variant: str) -> dict:
    """The config layer of ``name``'s preset ``variant`` ({} for none), once ``name`` is
    found.

    Raises
    ------
    ValueError
        A variant the controller does not have (listing those it has).
    """
    variants = controller_class(name).variants  # an unknown controller is refused too
    if not variant:
        return {}
    if variant not in variants:
        known = ", ".join(f"{name}+{v}" for v in variants) or f"none for {name}"
        raise ValueError(f"controller {name}+{variant}: no variant {variant!r}; known: {known}")
    return dict(variants[variant])


def _flat(layer: dict, prefix: str = "") -> str:
    """``adaptive.mode=fixed`` of ``{"adaptive": {"mode": "fixed"}}``."""
    items = []
    for key, value in layer.items():
        if isinstance(value, dict):
            items.append(_flat(value, f"{prefix}{key}."))
        else:
            items.append(f"{prefix}{key}={value}")
    return ", ".join(items)


def available_controllers() -> list[tuple[str, str]]:
    """Every controller ``mmvs list`` shows: (name, description), the shipped ones with
    their variants, then the installed plugins (a plugin that fails to load says why)."""
    rows = []
    for name, cls in BUILTIN.items():
        rows.append((name, cls.description))
        rows += [
            (f"{name}+{v}", f"{name} with {_flat(layer)}") for v, layer in cls.variants.items()
        ]
    for name, entry in _entry_point_controllers().items():
        try:
            rows.append((name, controller_class(name).description + f" ({entry.value})"))
        except ValueError as err:
            rows.append((name, f"does not load: {err}"))
    return rows


def choice_names() -> list[str]:
    """The names a campaign or ``--controller`` accepts without importing anything more:
    the shipped controllers, their variants and the aliases."""
    names = []
    for name, cls in BUILTIN.items():
        names += [name, *(f"{name}+{v}" for v in cls.variants)]
    return [*names, *ALIASES]
