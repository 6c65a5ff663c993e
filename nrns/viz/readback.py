"""Reading recordings back (`rerun.chunk.RrdReader`): rows per entity path as plain
Python values, and the state of an entity at a step, as the viewer would show it. Tests
and `tools/render_recording.py` use it."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from rerun.chunk import RrdReader

CONTROL_COLUMNS = ("rerun.controls.RowId", "log_time")


def recording_rows(path: Path, timeline: str = "step") -> dict[str, list[dict]]:
    """Every row of the recording at ``path``, per entity path, in log order: a dict of its
    component values (``"Archetype:field"`` keys), ``timeline`` (None for static rows)."""
    rows: dict[str, list[dict]] = defaultdict(list)
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        batch = batch.select([name for name in batch.schema.names if name not in CONTROL_COLUMNS])
        for values in batch.to_pylist():
            values.setdefault(timeline, None)
            rows[chunk.entity_path].append(values)
    for entity_rows in rows.values():
        entity_rows.sort(key=lambda r: -1 if r[timeline] is None else r[timeline])
    return dict(rows)


def latest_at(rows: dict[str, list[dict]], entity: str, step: int, timeline: str = "step") -> dict | None:
    """What the viewer shows of ``entity`` at ``step``: its last row logged at or before
    ``step``, with the components logged statically on top (static data shadows temporal
    data); None when there is none, or when a clear of the entity, or a recursive clear of
    a parent path, came after it (a clear at the same step counts as logged before it)."""
    static, found = {}, None
    for row in rows.get(entity, []):
        if row[timeline] is None:
            static.update({k: v for k, v in row.items() if v is not None})
        elif row[timeline] <= step:
            found = row
    if found is not None and (
        "Clear:is_recursive" in found or _cleared_after(rows, entity, found[timeline], step, timeline)
    ):
        found = None
    if found is None and not static:
        return None
    merged = dict(found or {timeline: None})
    merged.update({k: v for k, v in static.items() if k != timeline})
    return merged


def _cleared_after(rows: dict[str, list[dict]], entity: str, logged: int, step: int, timeline: str) -> bool:
    """Whether a parent path of ``entity`` was cleared recursively after ``logged`` and at
    or before ``step``."""
    parts = entity.strip("/").split("/")
    parents = ["/" + "/".join(parts[:depth]) for depth in range(1, len(parts))]
    return any(
        (row.get("Clear:is_recursive") or [False])[0] and row[timeline] is not None and logged < row[timeline] <= step
        for parent in parents
        for row in rows.get(parent, [])
    )


def blueprint_views(path: Path) -> set[tuple[str, str, str]]:
    """(view class, origin, name) of every view in the recording's default blueprint."""
    reader = RrdReader(Path(path))
    views = set()
    for store in reader.blueprints():
        for chunk in reader.stream(store=store).to_chunks():
            batch = chunk.to_record_batch()
            if "ViewBlueprint:class_identifier" in batch.schema.names:
                for kind, origin, name in zip(
                    *(
                        batch.column(f"ViewBlueprint:{c}").to_pylist()
                        for c in ("class_identifier", "space_origin", "display_name")
                    )
                ):
                    views.add((kind[0], origin[0], name[0]))
    return views
