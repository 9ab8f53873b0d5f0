"""Configuration of the graph and the offline twin (flat mapping or ROS 2 params file)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models
from hems_vibration.layouts.cost import TABLE6

SOURCES = ("model", "strut_bag", "floor_bag")
#: paper Table 6: cost per role group (pilot, crew, patient, equipment)
COSTS: dict[str, dict[str, float]] = {cid: dict(w) for cid, (_label, w) in TABLE6.items()}


@dataclass(frozen=True)
class GraphConfig:
    """Everything the graph and the offline twin need (units SI, times in s of data).

    models: spec for :func:`load_models`; layout_id: initial layout among the
    candidates ("" = the first; ``layout`` overrides it); source: ``model`` |
    ``strut_bag`` | ``floor_bag``; bag_path/bag_topic for the bag sources ("" =
    ``/hems/strut_elongation`` or ``/hems/floor_accel``); sample_rate_hz/duration_s
    for ``model`` (duration 0 = endless, live only); block_s: block length;
    nb_rev_hz: blade-passage frequency; tow_kg, rpm_variation, noise_fraction, seed:
    the model source's loads; hub_window_s: phasor window of the strut conversion (a
    sliding window evaluated at every sample, settled after one window);
    advisor_window_s and rerank_threshold (relative change of the hub phasors) for the
    advisor, rank_period_s: its estimate instants (every rank_period_s of data, so it
    ranks at most once per period); cost_id one of :data:`COSTS`; daily_exposure_h: the
    working day each person's A(8) is of (``SubjectRating.a8`` = A(8) of that many hours at
    the a_w so far; 8 h: A(8) = a_w). vehicle_family: scheduled streaming
    (:mod:`hems_vibration.graph_core.schedule`; ``strut_bag`` only): ``demo`` (the demo
    family), a demo-family ``.yaml`` or a parametric ``.npz``; "" = the fixed vehicle of
    ``models``; the ROM follows the bag's flight-condition channels, checked every
    schedule_period_s of data and re-interpolated when a parameter moved by more than
    schedule_tolerance x its grid spacing.
    """

    models: str = "demo"
    layout_id: str = ""
    source: str = "model"
    bag_path: str = ""
    bag_topic: str = ""
    sample_rate_hz: float = 1000.0
    duration_s: float = 10.0
    block_s: float = 1.0
    nb_rev_hz: float = 25.0
    tow_kg: float = 6500.0
    rpm_variation: float = 0.0
    noise_fraction: float = 0.0
    seed: int = 0
    hub_window_s: float = 1.0
    advisor_window_s: float = 2.0
    rerank_threshold: float = 0.05
    rank_period_s: float = 1.0
    cost_id: str = "equal"
    daily_exposure_h: float = 8.0
    vehicle_family: str = ""
    schedule_period_s: float = 0.1
    schedule_tolerance: float = 0.005
    layout: LayoutSpec | None = None

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise InputError(f"source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        if self.source != "model" and not self.bag_path:
            raise InputError(f"source {self.source!r} needs bag_path")
        for name in ("sample_rate_hz", "block_s", "nb_rev_hz", "hub_window_s", "advisor_window_s",
                     "rank_period_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be finite and > 0, got {v!r}")
        if self.cost_id not in COSTS:
            raise InputError(f"cost_id {self.cost_id!r} unknown (known: {', '.join(COSTS)})")
        d = self.daily_exposure_h
        if not (isinstance(d, (int, float)) and math.isfinite(d) and 0 < d <= 24):
            raise InputError(f"daily_exposure_h must be more than 0 and at most 24 h, got {d!r}")
        if self.vehicle_family:
            if self.source != "strut_bag":
                raise InputError(f"vehicle_family {self.vehicle_family!r} needs source strut_bag (a bag with "
                                 f"flight-condition channels); source {self.source!r} "
                                 + ("has none" if self.source == "model" else "does not use the vehicle model"))
            p, t = self.schedule_period_s, self.schedule_tolerance
            if not (isinstance(p, (int, float)) and math.isfinite(p) and p > 0):
                raise InputError(f"schedule_period_s must be finite and > 0, got {p!r}")
            if not (isinstance(t, (int, float)) and math.isfinite(t) and 0 <= t <= 1):
                raise InputError(f"schedule_tolerance must be in [0, 1] (fraction of the grid spacing), got {t!r}")

    @property
    def cost(self) -> dict[str, float]:
        return dict(COSTS[self.cost_id])

    @property
    def topic(self) -> str:
        return self.bag_topic or ("/hems/floor_accel" if self.source == "floor_bag" else "/hems/strut_elongation")

    def initial_layout(self, models: Models) -> LayoutSpec:
        if self.layout is not None:
            return self.layout
        if not models.candidates:
            raise InputError("no layout: the models have no candidate layouts")
        if not self.layout_id:
            return models.candidates[0]
        for c in models.candidates:
            if c.layout_id == self.layout_id:
                return c
        raise InputError(f"layout_id {self.layout_id!r} is not among the candidates "
                         f"({', '.join(c.layout_id for c in models.candidates)})")


SCALAR_FIELDS = tuple(f for f in GraphConfig.__dataclass_fields__ if f != "layout")


def config_from_mapping(d: Mapping[str, Any], where: str = "config",
                        base_dir: str | Path | None = None) -> GraphConfig:
    """GraphConfig from a flat mapping; unknown keys are errors naming ``where``.

    File references (``bag_path``, a ``file.py:function`` models spec) are made absolute
    by :func:`resolve_config_paths`: relative to ``base_dir``, the folder of the params
    file they were written in (None: command-line values, relative to the current
    directory), or ``package://hems_vibration/...``.
    """
    bad = sorted(set(d) - set(SCALAR_FIELDS))
    if bad:
        raise InputError(f"{where}: unknown key(s) {', '.join(bad)} (known: {', '.join(SCALAR_FIELDS)})")
    kw = {}
    for k, v in d.items():
        default = GraphConfig.__dataclass_fields__[k].default
        try:
            kw[k] = type(default)(v) if not isinstance(v, bool) else v
        except (TypeError, ValueError):
            raise InputError(f"{where}: {k} = {v!r} is not a {type(default).__name__}") from None
    return GraphConfig(**resolve_config_paths(kw, base_dir))


def params_file_sections(path: str | Path) -> dict[str, Mapping[str, Any]]:
    """Node section key (``/**``, ``vehicle``, ...) -> its ``ros__parameters`` mapping, in file order."""
    import yaml

    from hems_vibration.yamlio import safe_load

    p = Path(path)
    if not p.is_file():
        raise InputError(f"config file {str(p)!r} does not exist")
    try:
        doc = safe_load(p.read_text(encoding="utf-8-sig")) or {}
    except yaml.YAMLError as exc:
        raise InputError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping):
        raise InputError(f"{p}: expected a mapping of node sections at the top level")
    out: dict[str, Mapping[str, Any]] = {}
    for key, sec in doc.items():
        if not isinstance(sec, Mapping) or not isinstance(sec.get("ros__parameters"), Mapping):
            raise InputError(f"{p}: section {key!r} needs a 'ros__parameters' mapping")
        out[str(key)] = sec["ros__parameters"]
    return out


def load_params_file(path: str | Path, nodes: Sequence[str] = ()) -> dict[str, Any]:
    """Parameters of a ROS 2 params file: the ``/**`` section, then each node's section in ``nodes``."""
    sections = params_file_sections(path)
    out: dict[str, Any] = {}
    for key in ("/**", *nodes, *(f"/{n}" for n in nodes), *(f"/**/{n}" for n in nodes)):
        if key in sections:
            out.update(sections[key])
    return out


def config_from_params_file(path: str | Path, nodes: Sequence[str] = ("vehicle",)) -> GraphConfig:
    """GraphConfig from the graph fields of a ROS 2 params file (other node parameters ignored).

    Relative file references in it resolve relative to the file's folder, never the current directory.
    """
    params = load_params_file(path, nodes)
    return config_from_mapping({k: v for k, v in params.items() if k in SCALAR_FIELDS}, str(path),
                               base_dir=Path(path).resolve().parent)


#: parameters that hold file references (resolved like ``bag_path``); ``models`` only as ``file.py:function``
PATH_PARAMS = ("bag_path", "record_dir")


def resolve_config_paths(params: Mapping[str, Any], base_dir: str | Path | None) -> dict[str, Any]:
    """``params`` with every file reference absolute (see :func:`hems_vibration.resources.resolve_reference`).

    ``bag_path``/``record_dir``: the path; ``models``: the file of a ``file.py:function``
    spec (``demo`` and ``module:function`` are names, not files).
    """
    from hems_vibration.resources import resolve_reference

    out = dict(params)
    for name in PATH_PARAMS:
        if isinstance(out.get(name), str):
            out[name] = resolve_reference(out[name], base_dir)
    fam = out.get("vehicle_family")
    if isinstance(fam, str) and fam not in ("", "demo"):
        out["vehicle_family"] = resolve_reference(fam, base_dir)
    models = out.get("models")
    if isinstance(models, str) and ":" in models:
        mod, func = models.rsplit(":", 1)
        if mod.endswith(".py"):
            out["models"] = f"{resolve_reference(mod, base_dir)}:{func}"
    return out


#: the graph's shipped params file, inside the package's share directory
DEFAULT_PARAMS_FILE = "config/nodes/demo.yaml"


def default_params_file() -> Path:
    """The shipped params file (source tree or installed share directory, never the current directory).

    Raises :class:`InputError` saying where it looked: a command without ``--config``
    must not run another source than the shipped one silently.
    """
    from hems_vibration.resources import data_path

    try:
        return data_path(DEFAULT_PARAMS_FILE)
    except (FileNotFoundError, InputError) as exc:
        raise InputError(f"no --config given and the default params file {DEFAULT_PARAMS_FILE} was not found "
                         f"({exc}); pass --config FILE") from None


# ---------------------------------------------------------------- the graph's node set
#: executable (setup.py NODES, installed to lib/hems_vibration) of each node role
ROLE_EXECUTABLES = {"vehicle": "vehicle_node", "subject": "subject_node", "rater": "rater_node",
                    "layout_advisor": "layout_advisor_node"}


@dataclass(frozen=True)
class GraphNode:
    """One node of the graph: ``role`` (a section of the params file), ROS node ``name``, ``executable``
    (``ros2 run hems_vibration <executable>``) and, for a subject node, ``subject_id``."""

    role: str
    name: str
    executable: str
    subject_id: str = ""


def graph_nodes(cfg: GraphConfig, models: Models | None = None) -> tuple[GraphNode, ...]:
    """The nodes of the graph for ``cfg``: vehicle, one subject node per subject of any candidate layout
    (of the initial layout when there are no candidates), rater, layout advisor.

    The one definition of the node set: ``hems-vibration graph`` composes these in one
    process and ``launch/hems_graph.launch.py`` starts them as processes. ``models``
    defaults to ``load_models(cfg.models, vehicle=False)`` (the subjects only).
    """
    from hems_vibration.graph_core.models import load_models

    m = models if models is not None else load_models(cfg.models, vehicle=False)
    subject_ids: list[str] = []
    for lay in m.candidates or (cfg.initial_layout(m),):
        for s in lay.subject_ids:
            if s not in subject_ids:
                subject_ids.append(s)
    return (GraphNode("vehicle", "vehicle", ROLE_EXECUTABLES["vehicle"]),
            *(GraphNode("subject", f"subject_{s}", ROLE_EXECUTABLES["subject"], s) for s in subject_ids),
            GraphNode("rater", "rater", ROLE_EXECUTABLES["rater"]),
            GraphNode("layout_advisor", "layout_advisor", ROLE_EXECUTABLES["layout_advisor"]))
