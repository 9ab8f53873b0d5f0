"""Cabin layouts as the graph sees them: which subject sits on which attachment points."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hems_vibration.errors import InputError


@dataclass(frozen=True)
class Placement:
    """One subject of a layout: id, role and attachment points (e.g. ``("3L", "3R")``)."""

    subject_id: str
    role: str
    points: tuple[str, ...]

    @property
    def location(self) -> str:
        return "-".join(self.points)


@dataclass(frozen=True)
class LayoutSpec:
    """A cabin layout: which subject sits on which attachment points."""

    layout_id: str
    placements: tuple[Placement, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "placements", tuple(self.placements))
        if not self.layout_id:
            raise InputError("layout: layout_id must not be empty")
        ids = [p.subject_id for p in self.placements]
        if len(set(ids)) != len(ids):
            raise InputError(f"layout {self.layout_id!r}: subject ids {ids} are not unique")
        for p in self.placements:
            if not p.subject_id or "/" in p.subject_id or ":" in p.subject_id:
                raise InputError(f"layout {self.layout_id!r}: invalid subject id {p.subject_id!r}")
            if not p.points or any(not q or "." in q or "-" in q for q in p.points):
                raise InputError(f"layout {self.layout_id!r}: subject {p.subject_id!r} has invalid "
                                 f"location {p.location!r} (points joined with '-', no dots)")

    @classmethod
    def from_lists(cls, layout_id: str, subject_ids: Sequence[str], roles: Sequence[str],
                   locations: Sequence[str]) -> LayoutSpec:
        """From the three parallel arrays of a CabinLayout (locations like ``"3L-3R"``)."""
        if not (len(subject_ids) == len(roles) == len(locations)):
            raise InputError(f"layout {layout_id!r}: subject_ids ({len(subject_ids)}), roles ({len(roles)}) "
                             f"and locations ({len(locations)}) differ in length")
        return cls(str(layout_id), tuple(Placement(str(s), str(r), tuple(str(loc).split("-")))
                                         for s, r, loc in zip(subject_ids, roles, locations)))

    @property
    def subject_ids(self) -> tuple[str, ...]:
        return tuple(p.subject_id for p in self.placements)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(p.role for p in self.placements)

    @property
    def locations(self) -> tuple[str, ...]:
        return tuple(p.location for p in self.placements)

    def placement(self, subject_id: str) -> Placement | None:
        return next((p for p in self.placements if p.subject_id == subject_id), None)

    def points(self) -> tuple[str, ...]:
        """Attachment points in use, in order of first appearance."""
        seen: dict[str, None] = {}
        for p in self.placements:
            for q in p.points:
                seen.setdefault(q, None)
        return tuple(seen)


def layout_from_mapping(d: Mapping[str, Any], where: str = "layout") -> LayoutSpec:
    """LayoutSpec from ``{layout_id, subjects: [{id, role, location}]}`` (YAML form)."""
    try:
        subs = d["subjects"]
        return LayoutSpec.from_lists(str(d["layout_id"]), [s["id"] for s in subs], [s["role"] for s in subs],
                                     [s["location"] for s in subs])
    except (KeyError, TypeError) as exc:
        raise InputError(f"{where}: needs layout_id and subjects: [{{id, role, location}}] ({exc})") from None
