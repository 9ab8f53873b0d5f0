"""The dynamic models of the graph: vehicle ROM, subject factory, plant elements, candidate layouts.

:class:`Models` caches the feedback elements and the closed loops (vehicle + plant
elements + a layout's subjects) every stage of the graph shares.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hems_vibration import disk_cache
from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec, Placement
from hems_vibration.layouts.evaluate import Plant
from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import FeedbackElement


ElementFactory = Callable[[Placement], FeedbackElement]


@dataclass(frozen=True, eq=False)
class Models:
    """The dynamic models the graph needs.

    vehicle: the ROM (inputs ``hub.f*``, ``<dof>:force``; outputs ``<dof>:disp/vel/acc``,
    ``strutN:elongation``); make_element: subject placement -> FeedbackElement;
    plant_elements: feedback elements that belong to the plant (absorbers of the
    modified plant), coupled in every layout; candidates: the candidate layouts
    (ranked by the advisor; the first is the baseline of the normalisation).
    """

    vehicle: StateSpace
    make_element: ElementFactory
    plant_elements: tuple[FeedbackElement, ...] = ()
    plant_id: str = "nominal"
    candidates: tuple[LayoutSpec, ...] = ()
    _elements: dict = field(default_factory=dict, repr=False)
    _coupled: dict = field(default_factory=dict, repr=False)

    def plant(self) -> Plant:
        """The vehicle with the plant elements, as the layout evaluation takes it."""
        return Plant(self.plant_id, self.vehicle, tuple(self.plant_elements))

    def nominal(self) -> Models:
        """The same vehicle and subjects without the plant elements (the paper's normalisation plant)."""
        if not self.plant_elements:
            return self
        return replace(self, plant_elements=(), plant_id="nominal", _coupled={})

    def coupled(self, layout: LayoutSpec) -> StateSpace:
        """The closed loop of the vehicle with ``layout``'s subjects and the plant elements (cached)."""
        key = tuple((p.subject_id, p.role, p.points) for p in layout.placements)
        T = self._coupled.get(key)
        if T is None:
            T = couple_elements(self.vehicle, layout_elements(self, layout))
            T.modal_form  # decompose once: every sub-model selected from T shares it
            self._coupled[key] = T
        return T

    def element(self, p: Placement) -> FeedbackElement:
        """The (cached) feedback element of a placement."""
        key = (p.subject_id, p.role, p.points)
        e = self._elements.get(key)
        if e is None:
            e = self.make_element(p)
            if e.element_id != p.subject_id:
                raise InputError(f"element factory returned id {e.element_id!r} for subject {p.subject_id!r}")
            # the rating model's decomposition is made on first use and shared by all its selections
            # (statespace._share_decompositions): a subject node whose simulator is on disk never makes it
            self._elements[key] = e
        return e


def resolve_callable(spec: str) -> Callable[..., Any]:
    """``"pkg.module:function"`` or ``"/path/file.py:function"`` -> the function."""
    if ":" not in spec:
        raise InputError(f"{spec!r}: expected 'module:function' or 'file.py:function'")
    mod_name, func = spec.rsplit(":", 1)
    if mod_name.endswith(".py"):
        path = Path(mod_name)
        if not path.is_file():
            raise InputError(f"{spec!r}: no such file {path}")
        name = f"_hems_plugin_{abs(hash(str(path.resolve())))}"
        mod = sys.modules.get(name)
        if mod is None:
            s = importlib.util.spec_from_file_location(name, path)
            assert s is not None and s.loader is not None
            mod = importlib.util.module_from_spec(s)
            sys.modules[name] = mod
            s.loader.exec_module(mod)
    else:
        try:
            mod = importlib.import_module(mod_name)
        except ImportError as exc:
            raise InputError(f"{spec!r}: cannot import {mod_name}: {exc}") from None
    try:
        return getattr(mod, func)
    except AttributeError:
        raise InputError(f"{spec!r}: module {mod_name} has no {func!r}") from None


_MODELS_CACHE: dict[tuple[str, bool], Models] = {}


def load_models(spec: str, vehicle: bool = True, **kwargs: Any) -> Models:
    """Models from a spec string.

    ``"demo"`` / ``"demo_modified"``: the project's demo helicopter and subject library
    (``hems_vibration.vehicle`` / ``hems_vibration.subjects``); ``"module:function"``
    or ``"file.py:function"``: a function returning :class:`Models` (called with
    ``vehicle=False`` by nodes that need only the subjects, so it may skip the vehicle).
    """
    key = (spec, vehicle)
    if not kwargs and key in _MODELS_CACHE:  # one process composing several nodes builds them once
        return _MODELS_CACHE[key]
    m = _load_models(spec, vehicle=vehicle, **kwargs)
    if not kwargs:
        _MODELS_CACHE[key] = m
    return m


def _load_models(spec: str, **kwargs: Any) -> Models:
    if spec in ("demo", "demo_modified"):
        return demo_models(modified=spec == "demo_modified", **kwargs)
    models = resolve_callable(spec)(**kwargs)
    if not isinstance(models, Models):
        raise InputError(f"models {spec!r}: returned {type(models).__name__}, not pipeline.Models")
    return models


def demo_models(modified: bool = False, vehicle: bool = True, cabin_path: str | Path | None = None) -> Models:
    """The demo helicopter, the demo cabin's subjects and its candidate layouts.

    Vehicle: :func:`hems_vibration.vehicle.demo_helicopter.load_demo_helicopter`; cabin:
    ``config/cabin/demo_cabin.yaml``, candidates from the layout enumerator (the
    paper's eight), elements from :func:`hems_vibration.layouts.elements.default_builder`;
    ``modified``: plus one tuned absorber per strut (:mod:`hems_vibration.vehicle.modified`).
    """
    from hems_vibration.layouts.cabin import load_cabin
    from hems_vibration.layouts.elements import default_builder
    from hems_vibration.resources import data_path
    from hems_vibration.layouts.enumerate import enumerate_layouts

    cabin = load_cabin(Path(cabin_path) if cabin_path else data_path("config/cabin/demo_cabin.yaml"))
    specs = {s.subject_id: s for s in cabin.subjects}
    cands = tuple(LayoutSpec.from_lists(lay.layout_id, list(lay.subject_ids),
                                        [specs[s].role for s in lay.subject_ids],
                                        [lay.location(s) for s in lay.subject_ids])
                  for lay in enumerate_layouts(cabin))

    def make(p: Placement) -> FeedbackElement:
        if p.subject_id not in specs:
            raise InputError(f"subject {p.subject_id!r} is not in the demo cabin ({', '.join(specs)})")
        return default_builder(cabin, specs[p.subject_id], p.points)

    veh = None
    plant: tuple[FeedbackElement, ...] = ()
    if vehicle:
        heli = cached_demo_helicopter()
        veh = heli.rom
        if modified:
            from hems_vibration.vehicle.modified import strut_absorbers

            plant = strut_absorbers(heli)
    return Models(vehicle=veh, make_element=make, plant_elements=plant,  # type: ignore[arg-type]
                  plant_id="modified" if modified else "nominal", candidates=cands)


def couple_elements(G: StateSpace, elements: Sequence[FeedbackElement]) -> StateSpace:
    """Closed loop of ``G`` with ``elements`` (:func:`hems_vibration.coupling.couple`).

    States are stacked ``[vehicle, element 1, element 2, ...]``, which is what lets
    :class:`VehicleStream` carry states across a layout change.
    """
    from hems_vibration.coupling import couple

    return couple(G, list(elements)) if elements else G


def layout_elements(models: Models, layout: LayoutSpec) -> list[FeedbackElement]:
    return [models.element(p) for p in layout.placements] + list(models.plant_elements)


def used_dofs(models: Models, layout: LayoutSpec) -> tuple[str, ...]:
    """Attachment DOFs the subjects of ``layout`` use, in layout order."""
    seen: dict[str, None] = {}
    for p in layout.placements:
        for d in models.element(p).dofs:
            seen.setdefault(d, None)
    return tuple(seen)


# --- on-disk cache of the demo helicopter ---
# Building it (frame FE assembly, eigensolution, residual vectors) is the same every run
# and about a second of CPU, a fifth of a replay's start-up; unpickling takes milliseconds.
# what the built model is a function of, besides its YAML: the code that builds it
_BUILD_MODULES = ("hems_vibration.vehicle.demo_helicopter", "hems_vibration.vehicle.frame_fe",
                  "hems_vibration.vehicle.modal", "hems_vibration.statespace", "hems_vibration.yamlio")


def demo_helicopter_key(config_path: Path) -> str:
    """Hash of everything the built demo helicopter depends on: the YAML's bytes and where it is,
    the source of the modules that build it, and the numpy / scipy / Python versions.

    The path is part of it because the built model records it (``config_path``, from which
    a study checks that a family is built on its vehicle): keyed by content alone, a checkout
    elsewhere was served a model naming the first checkout's files."""
    p = Path(config_path).resolve()
    return disk_cache.content_key(_BUILD_MODULES, p.read_bytes(), str(p).encode())


def cached_demo_helicopter(config_path: str | Path | None = None) -> Any:
    """:func:`~hems_vibration.vehicle.demo_helicopter.load_demo_helicopter`, kept on disk under
    :func:`hems_vibration.disk_cache.cache_dir` keyed by :func:`demo_helicopter_key` (a changed
    input is a new key, never a stale model)."""
    from hems_vibration.vehicle.demo_helicopter import default_config_path

    path = (Path(config_path) if config_path is not None else default_config_path()).resolve()
    return _cached_heli(str(path), demo_helicopter_key(path), disk_cache.cache_dir())


@functools.lru_cache(maxsize=8)
def _cached_heli(path: str, key: str, where: Path | None) -> Any:
    from hems_vibration.vehicle.demo_helicopter import DemoHelicopter, load_demo_helicopter

    return disk_cache.cached("demo_helicopter", key, where, lambda: load_demo_helicopter(path),
                             lambda x: isinstance(x, DemoHelicopter))


# --- on-disk cache of the demo helicopter family (five builds of the demo helicopter) ---
#: what the built family is a function of besides its YAML and its base helicopter's YAML
_FAMILY_MODULES = _BUILD_MODULES + ("hems_vibration.vehicle.demo_family", "hems_vibration.vehicle.parametric",
                                    "hems_vibration.vehicle.sources")


def cached_demo_family(path: str | Path | None = None) -> Any:
    """:func:`~hems_vibration.vehicle.demo_family.load_demo_family`, kept on disk like
    :func:`cached_demo_helicopter`, keyed by the family's YAML, its base helicopter's YAML and
    the source of the modules that build it (a build is five FE builds, about 2 s of CPU)."""
    from hems_vibration.vehicle.demo_family import default_family_path, read_family_config

    p = (Path(path) if path is not None else default_family_path()).resolve()
    base = Path(read_family_config(p).base_path)
    # the paths too: the family records them (see demo_helicopter_key)
    key = disk_cache.content_key(_FAMILY_MODULES, p.read_bytes(), base.read_bytes(), str(p).encode(),
                                 str(base.resolve()).encode())
    return _cached_family(str(p), key, disk_cache.cache_dir())


@functools.lru_cache(maxsize=4)
def _cached_family(path: str, key: str, where: Path | None) -> Any:
    from hems_vibration.vehicle.demo_family import DemoFamily, load_demo_family

    return disk_cache.cached("demo_family", key, where, lambda: load_demo_family(path),
                             lambda x: isinstance(x, DemoFamily))
