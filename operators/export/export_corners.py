"""A bake whose shading splits (``corners``) in the glTF export: its rows as face-corner
attributes, which Blender's exporter writes per glTF vertex (it splits vertices where
corners differ, as it does for normals), so every reader of ``_PRT_NNN``, COLOR_0 and
the rest finds one value per glTF vertex, as for any bake.

For the export only, with everything put back by ``undo`` (an ExitStack): each stored
POINT attribute with extra rows steps aside (renamed without its underscore, so the
exporter leaves it) for a CORNER attribute of its name holding every corner's row; the
corners' row index steps aside too, and the extra rows' ID property arrays are taken off
the mesh (the exporter would write them as JSON extras).
"""

import contextlib

import numpy as np

from ..data import corners

_ASIDE = "prt_aside"  # the prefix of a stored attribute while its corners stand in for it


def _set_aside(mesh, name: str) -> str:
    attr = mesh.attributes[name]
    attr.name = aside = _ASIDE + name
    return aside


def _restore(mesh, name: str, aside: str) -> None:
    temp = mesh.attributes.get(name)
    if temp is not None:
        mesh.attributes.remove(temp)
    kept = mesh.attributes.get(aside)
    if kept is not None:
        kept.name = name


def temporary_corner_rows(mesh, undo: contextlib.ExitStack) -> None:
    """Every stored per-row attribute of ``mesh`` as a CORNER attribute for the exporter."""
    split = corners.stored(mesh)
    if split is None:
        return
    named = corners.extra_names(mesh)
    per_row = {n: corners.full_rows(mesh, n) for n in named}
    taken = corners.take_all(mesh)
    undo.callback(corners.put_all, mesh, taken)
    for name in named + [corners.ROW_ATTRIBUTE]:
        attr = mesh.attributes[name]
        kind = attr.data_type
        aside = _set_aside(mesh, name)
        undo.callback(_restore, mesh, name, aside)
        if name == corners.ROW_ATTRIBUTE:
            continue
        field = "value" if kind == "FLOAT" else "vector"
        values = np.ascontiguousarray(split.expand(per_row[name]), dtype=np.float32)
        mesh.attributes.new(name, kind, "CORNER").data.foreach_set(field, values.ravel())


def corner_values(mesh, per_row: np.ndarray) -> tuple[str, np.ndarray]:
    """(domain, values) to hold ``per_row`` (rows, ...) in a temporary attribute: POINT
    as it is, or CORNER, each corner its row's, where the shading splits."""
    split = corners.stored(mesh)
    return ("POINT", per_row) if split is None else ("CORNER", split.expand(per_row))


def _remove(mesh, name: str) -> None:
    attr = mesh.attributes.get(name)
    if attr is not None:
        mesh.attributes.remove(attr)
