"""Cabin description: attachment points, the subjects to place, and layout rules as data.

A cabin file (YAML, see ``config/cabin/demo_cabin.yaml``) holds, under the key
``cabin``:

- ``attachment_points``: label, position (m, REP 103 body frame), row, side;
- ``sides``: the lateral order of the side labels (``[L, R]``);
- ``subjects``: id, role, model parameter file, mounting pattern
  (``single`` point, two points ``lateral`` = same row, or two points
  ``longitudinal`` = same side), and for two-point subjects whose orientation
  matters the names of the parts at their two points (``ends: [head, feet]``);
- ``interchangeable``: groups of subjects that are physically identical, so a
  layout is a *set* of their placements (the two crew);
- ``rules``: the layout rules, each with an id (see :data:`RULE_TYPES`).

Two points are *adjacent* when they are neighbours in the same row (side
indices differ by one) or on the same side in consecutive rows; diagonal
neighbours only when ``adjacency: {diagonal: true}`` (docs/layouts.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hems_vibration.errors import InputError
from hems_vibration.layouts._yaml import Where, load_yaml
from hems_vibration.resources import resolve_reference

__all__ = [
    "MOUNT_PATTERNS",
    "RULE_TYPES",
    "AttachmentPoint",
    "Mount",
    "SubjectSpec",
    "Rule",
    "Cabin",
    "load_cabin",
    "parse_cabin",
]

MOUNT_PATTERNS = ("single", "lateral", "longitudinal")

#: Rule types and what they demand of a layout.
RULE_TYPES = {
    "fixed": "each listed subject sits exactly on the given point(s), in the given order",
    "exclusive": "each of the listed points (or 'all') holds at most one subject",
    "forbidden": "the listed subjects use none of the listed points",
    "adjacent": "each listed subject has a point adjacent to the target subject "
    "(or to the named part of it, e.g. the patient's head end)",
    "mutually_adjacent": "the listed subjects sit next to each other: their adjacency "
    "graph is connected (for two subjects: they are adjacent)",
}


@dataclass(frozen=True)
class AttachmentPoint:
    """A structural mounting location on the cabin floor.

    ``position``: (x, y, z) in m, vehicle body frame (REP 103: x fwd, y left).
    """

    label: str
    position: tuple[float, float, float]
    row: int
    side: str


@dataclass(frozen=True)
class Mount:
    """Mounting pattern: ``single``; ``lateral`` (two points in one row, ``span``
    side positions apart); ``longitudinal`` (two points on one side, ``span`` rows apart)."""

    pattern: str
    span: int = 1

    @property
    def n_points(self) -> int:
        return 1 if self.pattern == "single" else 2


@dataclass(frozen=True)
class SubjectSpec:
    """A subject to place.

    ``model``: absolute path of the model parameter file; ``ends``: names of the
    parts at the mounting points in order (``("head", "feet")``), empty when the
    subject is symmetric (then the two orientations are one placement);
    ``rating``: rating output used in the vibration index (``None``: the
    element's first rating point).
    """

    subject_id: str
    role: str
    model: str
    mount: Mount
    ends: tuple[str, ...] = ()
    rating: str | None = None
    label: str = ""

    @property
    def oriented(self) -> bool:
        return bool(self.ends)


@dataclass(frozen=True)
class Rule:
    """A layout rule (see :data:`RULE_TYPES`).

    ``where`` locates it in its file for messages; ``placements`` (fixed) maps
    subject -> points; ``subjects``/``points`` are the listed subjects/points;
    ``target``/``part`` name the other subject of an adjacency and its part.
    """

    rule_id: str
    kind: str
    where: str
    subjects: tuple[str, ...] = ()
    points: tuple[str, ...] = ()
    placements: tuple[tuple[str, tuple[str, ...]], ...] = ()
    target: str | None = None
    part: str | None = None
    all_points: bool = False
    text: str = ""

    def involved(self) -> tuple[str, ...]:
        """Every subject the rule mentions."""
        out = list(self.subjects) + [s for s, _ in self.placements]
        if self.target is not None:
            out.append(self.target)
        return tuple(dict.fromkeys(out))

    def describe(self) -> str:
        return f"rule {self.rule_id!r} ({self.kind}, {self.where})"


@dataclass(frozen=True)
class Cabin:
    """A cabin: points, subjects, rules. ``source`` is the file it came from."""

    name: str
    source: str
    axis: str
    sides: tuple[str, ...]
    points: tuple[AttachmentPoint, ...]
    subjects: tuple[SubjectSpec, ...]
    rules: tuple[Rule, ...]
    interchangeable: tuple[tuple[str, ...], ...] = ()
    diagonal_adjacency: bool = False
    layout_sort: tuple[str, ...] = ()

    # ---- look-ups -----------------------------------------------------------
    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(p.label for p in self.points)

    @property
    def subject_ids(self) -> tuple[str, ...]:
        return tuple(s.subject_id for s in self.subjects)

    def point(self, label: str) -> AttachmentPoint:
        for p in self.points:
            if p.label == label:
                return p
        raise InputError(f"{self.source}: no attachment point {label!r}")

    def subject(self, subject_id: str) -> SubjectSpec:
        for s in self.subjects:
            if s.subject_id == subject_id:
                return s
        raise InputError(f"{self.source}: no subject {subject_id!r}")

    def dof(self, label: str) -> str:
        """Vehicle DOF name of a point (``"3L.z"``)."""
        return f"{label}.{self.axis}"

    def rule(self, rule_id: str) -> Rule:
        for r in self.rules:
            if r.rule_id == rule_id:
                return r
        raise InputError(f"{self.source}: no rule {rule_id!r}")

    def side_index(self, side: str) -> int:
        return self.sides.index(side)

    def adjacent(self, a: str, b: str) -> bool:
        """Whether points ``a`` and ``b`` are adjacent (never a point with itself)."""
        if a == b:
            return False
        pa, pb = self.point(a), self.point(b)
        dr = abs(pa.row - pb.row)
        ds = abs(self.side_index(pa.side) - self.side_index(pb.side))
        if (dr, ds) in ((0, 1), (1, 0)):
            return True
        return self.diagonal_adjacency and dr == 1 and ds == 1

    def group_of(self, subject_id: str) -> tuple[str, ...] | None:
        for g in self.interchangeable:
            if subject_id in g:
                return g
        return None

    # ---- variants (for what-if studies and tests) -----------------------------
    def without_rule(self, rule_id: str) -> Cabin:
        self.rule(rule_id)
        return dataclasses.replace(self, rules=tuple(r for r in self.rules if r.rule_id != rule_id))

    def with_rules(self, rules: tuple[Rule, ...]) -> Cabin:
        return dataclasses.replace(self, rules=tuple(rules))


# ---------------------------------------------------------------------------- parsing
_CABIN_FIELDS = (
    "name", "axis", "sides", "attachment_points", "subjects", "interchangeable",
    "rules", "adjacency", "layout_sort", "description",
)
_POINT_FIELDS = ("label", "position", "row", "side")
_SUBJECT_FIELDS = ("id", "role", "model", "mount", "ends", "rating", "label", "span")
_RULE_FIELDS = ("id", "type", "subjects", "points", "placements", "to", "part", "text")
_AXES = ("x", "y", "z")


def load_cabin(path: str | Path) -> Cabin:
    """Read the ``cabin`` section of a cabin YAML file."""
    p = Path(path)
    doc = load_yaml(p, "cabin")
    root = Where(str(p))
    top = root.mapping(doc)
    return parse_cabin(root.required(top, "cabin"), source=str(p), base_dir=p.parent, where=root / "cabin")


def parse_cabin(data: Any, source: str, base_dir: str | Path = ".", where: Where | None = None) -> Cabin:
    """Validate a cabin mapping (the ``cabin`` section) and build a :class:`Cabin`.

    Model paths are resolved relative to ``base_dir``. Every error names the
    file, the field and the offending value.
    """
    w = where if where is not None else Where(source, "cabin")
    m = w.mapping(data, _CABIN_FIELDS)
    name = (w / "name").string(m.get("name", Path(source).stem))
    axis = (w / "axis").string(m.get("axis", "z"))
    if axis not in _AXES:
        raise (w / "axis").error(f"must be one of {_AXES}, got {axis!r}")
    sides = (w / "sides").names(w.required(m, "sides"))
    if len(set(sides)) != len(sides):
        raise (w / "sides").error(f"side labels must be unique, got {list(sides)}")

    points = _parse_points(w / "attachment_points", w.required(m, "attachment_points"), sides)
    labels = {p.label for p in points}
    subjects = _parse_subjects(w / "subjects", w.required(m, "subjects"), Path(base_dir))
    by_id = {s.subject_id: s for s in subjects}

    adjacency = (w / "adjacency").mapping(m.get("adjacency", {}), ("diagonal",))
    diagonal = (w / "adjacency" / "diagonal").boolean(adjacency.get("diagonal", False))

    groups = []
    for i, g in enumerate((w / "interchangeable").sequence(m.get("interchangeable", []))):
        gw = w / "interchangeable" / i
        members = gw.names(g)
        if len(members) < 2 or len(set(members)) != len(members):
            raise gw.error(f"an interchangeable group needs two or more distinct subjects, got {list(members)}")
        for s in members:
            if s not in by_id:
                raise gw.error(f"unknown subject {s!r}")
            if any(s in other for other in groups):
                raise gw.error(f"subject {s!r} is in two interchangeable groups")
        first = by_id[members[0]]
        for s in members[1:]:
            o = by_id[s]
            if (o.role, o.model, o.mount, o.ends, o.rating) != (
                first.role, first.model, first.mount, first.ends, first.rating
            ):
                raise gw.error(
                    f"subjects {first.subject_id!r} and {s!r} differ (role, model, mount, ends or "
                    "rating), so they are not interchangeable"
                )
        groups.append(members)

    rules = _parse_rules(w / "rules", m.get("rules", []), labels, by_id)
    _check_symmetric_rules(rules, groups)

    layout_sort = (w / "layout_sort").names(m.get("layout_sort", [])) if "layout_sort" in m else ()
    for s in layout_sort:
        if s not in by_id:
            raise (w / "layout_sort").error(f"unknown subject {s!r}")

    return Cabin(
        name=name,
        source=source,
        axis=axis,
        sides=sides,
        points=points,
        subjects=subjects,
        rules=rules,
        interchangeable=tuple(groups),
        diagonal_adjacency=diagonal,
        layout_sort=layout_sort,
    )


def _parse_points(w: Where, data: Any, sides: tuple[str, ...]) -> tuple[AttachmentPoint, ...]:
    out: list[AttachmentPoint] = []
    seen: dict[str, int] = {}
    grid: dict[tuple[int, str], str] = {}
    items = w.sequence(data)
    if not items:
        raise w.error("needs at least one attachment point")
    for i, item in enumerate(items):
        pw = w / i
        pm = pw.mapping(item, _POINT_FIELDS)
        label = (pw / "label").name(pw.required(pm, "label"))
        if label in seen:
            raise (pw / "label").error(f"duplicate attachment point {label!r} (also at [{seen[label]}])")
        seen[label] = i
        pos_raw = (pw / "position").sequence(pw.required(pm, "position"))
        if len(pos_raw) != 3:
            raise (pw / "position").error(f"must be [x, y, z] in m, got {pos_raw!r}")
        pos = tuple((pw / "position" / j).number(v) for j, v in enumerate(pos_raw))
        row = (pw / "row").integer(pw.required(pm, "row"))
        side = (pw / "side").string(pw.required(pm, "side"))
        if side not in sides:
            raise (pw / "side").error(f"side {side!r} is not one of the cabin's sides {list(sides)}")
        if (row, side) in grid:
            raise pw.error(f"points {grid[(row, side)]!r} and {label!r} are both at row {row}, side {side}")
        grid[(row, side)] = label
        out.append(AttachmentPoint(label=label, position=pos, row=row, side=side))  # type: ignore[arg-type]
    return tuple(out)


def _parse_mount(w: Where, sm: Mapping[str, Any]) -> Mount:
    raw = w.required(sm, "mount")
    if isinstance(raw, Mapping):
        mm = (w / "mount").mapping(raw, ("pattern", "span"))
        pattern = (w / "mount" / "pattern").string((w / "mount").required(mm, "pattern"))
        span = (w / "mount" / "span").integer(mm.get("span", 1), minimum=1)
    else:
        pattern = (w / "mount").string(raw)
        span = (w / "span").integer(sm.get("span", 1), minimum=1)
    if pattern not in MOUNT_PATTERNS:
        raise (w / "mount").error(f"unknown mounting pattern {pattern!r} (allowed: {', '.join(MOUNT_PATTERNS)})")
    return Mount(pattern=pattern, span=span)


def _parse_subjects(w: Where, data: Any, base_dir: Path) -> tuple[SubjectSpec, ...]:
    out: list[SubjectSpec] = []
    seen: set[str] = set()
    items = w.sequence(data)
    if not items:
        raise w.error("needs at least one subject")
    for i, item in enumerate(items):
        sw = w / i
        sm = sw.mapping(item, _SUBJECT_FIELDS)
        sid = (sw / "id").name(sw.required(sm, "id"))
        if sid in seen:
            raise (sw / "id").error(f"duplicate subject id {sid!r}")
        seen.add(sid)
        role = (sw / "role").name(sw.required(sm, "role"))
        model_raw = (sw / "model").string(sw.required(sm, "model"))
        model = Path(resolve_reference(model_raw, base_dir, str(sw / "model")))  # the file's folder or package://
        if not model.is_file():
            raise (sw / "model").error(f"model parameter file {model_raw!r} does not exist (looked for {model})")
        mount = _parse_mount(sw, sm)
        ends: tuple[str, ...] = ()
        if "ends" in sm:
            ends = (sw / "ends").names(sm["ends"])
            if len(ends) != mount.n_points or len(set(ends)) != len(ends):
                raise (sw / "ends").error(
                    f"needs {mount.n_points} distinct part names for mount {mount.pattern!r}, got {list(ends)}"
                )
            if mount.n_points == 1:
                raise (sw / "ends").error("a single-point subject has no ends to name")
        rating = (sw / "rating").string(sm["rating"]) if "rating" in sm else None
        label = (sw / "label").string(sm["label"]) if "label" in sm else ""
        out.append(
            SubjectSpec(subject_id=sid, role=role, model=str(model), mount=mount, ends=ends,
                        rating=rating, label=label)
        )
    return tuple(out)


def _parse_rules(
    w: Where, data: Any, labels: set[str], subjects: dict[str, SubjectSpec]
) -> tuple[Rule, ...]:
    out: list[Rule] = []
    seen: set[str] = set()

    def subj(rw: Where, name: str) -> str:
        if name not in subjects:
            raise rw.error(f"unknown subject {name!r} (subjects: {', '.join(subjects)})")
        return name

    def point(rw: Where, name: str) -> str:
        if name not in labels:
            raise rw.error(f"unknown attachment point {name!r}")
        return name

    for i, item in enumerate(w.sequence(data)):
        rw = w / i
        rm = rw.mapping(item, _RULE_FIELDS)
        rid = (rw / "id").name(rw.required(rm, "id"))
        if rid in seen:
            raise (rw / "id").error(f"duplicate rule id {rid!r}")
        seen.add(rid)
        kind = (rw / "type").string(rw.required(rm, "type"))
        if kind not in RULE_TYPES:
            raise (rw / "type").error(f"unknown rule type {kind!r} (allowed: {', '.join(RULE_TYPES)})")
        text = (rw / "text").string(rm["text"]) if "text" in rm else ""
        allowed = {
            "fixed": {"placements"},
            "exclusive": {"points"},
            "forbidden": {"subjects", "points"},
            "adjacent": {"subjects", "to", "part"},
            "mutually_adjacent": {"subjects"},
        }[kind] | {"id", "type", "text"}
        for k in rm:
            if k not in allowed:
                raise (rw / str(k)).error(f"field {k!r} does not apply to a {kind!r} rule")
        where = str(rw)
        if kind == "fixed":
            pm = (rw / "placements").mapping(rw.required(rm, "placements"))
            if not pm:
                raise (rw / "placements").error("needs at least one subject")
            placements = []
            for s, pts in pm.items():
                pw = rw / "placements" / str(s)
                sid = subj(pw, str(s))
                names = pw.names(pts)
                n = subjects[sid].mount.n_points
                if len(names) != n:
                    raise pw.error(
                        f"subject {sid!r} mounts on {n} point(s) ({subjects[sid].mount.pattern}), "
                        f"got {list(names)}"
                    )
                placements.append((sid, tuple(point(pw, p) for p in names)))
            out.append(Rule(rule_id=rid, kind=kind, where=where, placements=tuple(placements), text=text))
        elif kind == "exclusive":
            raw = rm.get("points", "all")
            if raw == "all":
                out.append(Rule(rule_id=rid, kind=kind, where=where, all_points=True, text=text))
            else:
                pts = (rw / "points").names(raw)
                out.append(Rule(rule_id=rid, kind=kind, where=where,
                                points=tuple(point(rw / "points", p) for p in pts), text=text))
        elif kind == "forbidden":
            ss = tuple(subj(rw / "subjects", s) for s in (rw / "subjects").names(rw.required(rm, "subjects")))
            pts = tuple(point(rw / "points", p) for p in (rw / "points").names(rw.required(rm, "points")))
            out.append(Rule(rule_id=rid, kind=kind, where=where, subjects=ss, points=pts, text=text))
        elif kind == "adjacent":
            ss = tuple(subj(rw / "subjects", s) for s in (rw / "subjects").names(rw.required(rm, "subjects")))
            target = subj(rw / "to", (rw / "to").string(rw.required(rm, "to")))
            if target in ss:
                raise (rw / "to").error(f"subject {target!r} cannot be adjacent to itself")
            part = None
            if "part" in rm:
                part = (rw / "part").string(rm["part"])
                if part not in subjects[target].ends:
                    raise (rw / "part").error(
                        f"subject {target!r} has no part {part!r} (its ends: {list(subjects[target].ends)})"
                    )
            out.append(Rule(rule_id=rid, kind=kind, where=where, subjects=ss, target=target, part=part,
                            text=text))
        else:  # mutually_adjacent
            ss = tuple(subj(rw / "subjects", s) for s in (rw / "subjects").names(rw.required(rm, "subjects")))
            if len(ss) < 2 or len(set(ss)) != len(ss):
                raise (rw / "subjects").error(f"needs two or more distinct subjects, got {list(ss)}")
            out.append(Rule(rule_id=rid, kind=kind, where=where, subjects=ss, text=text))
    return tuple(out)


def _check_symmetric_rules(rules: tuple[Rule, ...], groups: list[tuple[str, ...]]) -> None:
    """Interchangeable subjects must be treated alike by every rule, or a layout
    as a *set* of their placements would not be well defined."""
    for r in rules:
        for g in groups:
            fields = {
                "subjects": set(r.subjects),
                "placements": {s for s, _ in r.placements},
                "to": {r.target} if r.target else set(),
            }
            for field, names in fields.items():
                hit = names & set(g)
                if hit and (hit != set(g) or field != "subjects"):
                    raise InputError(
                        f"{r.where}: {r.describe()} names {sorted(hit)} in {field!r} but "
                        f"{list(g)} are declared interchangeable; a rule must list all of them in "
                        "'subjects' or none (or drop the interchangeable group)"
                    )
