"""The 3D views' shading while the PRT colours are shown: Solid mode, Attribute colour,
Flat lighting, so the viewport shows the ``PRT`` colour attribute itself; each view's
own shading kept and put back. ``prt.preview`` toggles it; a bake from the panel shows
its colours the same way at once, and undoing that bake puts the shading back
(``restore_after_undo``): view shading is screen data, which Blender's undo does not
hold.
"""

import bpy

_saved: dict = {}  # 3D view space pointer -> (type, color_type, light)
_shown_for: list = []  # names of the objects a bake showed the colours of


def views(context):
    """(area, 3D view space) of every 3D view of the context's screen, or of every window's."""
    screens = [context.screen] if context.screen else [w.screen for w in context.window_manager.windows]
    for screen in screens:
        for area in screen.areas:
            if area.type == "VIEW_3D":
                for space in area.spaces:
                    if space.type == "VIEW_3D":
                        yield area, space


def showing(shown) -> bool:
    """Whether every one of the views ``shown`` shows the colours (``show`` changed it)."""
    return all(space.as_pointer() in _saved for _, space in shown)


def show(shown, objects=()) -> int:
    """Show the PRT colours unlit in the views ``shown`` ((area, 3D view space), as
    ``views`` gives them), each one's shading kept to put back; ``objects``: those a bake just
    baked (undoing their bake restores the shading). Returns how many views changed."""
    for area, space in shown:
        shading = space.shading
        _saved.setdefault(space.as_pointer(), (shading.type, shading.color_type, shading.light))
        shading.type, shading.color_type, shading.light = "SOLID", "VERTEX", "FLAT"
        area.tag_redraw()
    _shown_for[:] = [o.name for o in objects] if shown else _shown_for
    return len(shown)


def restore(shown) -> None:
    """Put back the shading ``show`` changed in each of the views ``shown``."""
    for area, space in shown:
        saved = _saved.pop(space.as_pointer(), None)
        if saved is not None:
            space.shading.type, space.shading.color_type, space.shading.light = saved
            area.tag_redraw()
    _shown_for.clear()


@bpy.app.handlers.persistent
def restore_after_undo(*_args) -> None:
    """undo_post: once no object a bake showed the colours of holds a bake any more
    (the bake undone), put the views' shading back."""
    if not _shown_for or not _saved:
        return
    objects = [bpy.data.objects.get(name) for name in _shown_for]
    if any(o is not None and o.type == "MESH" and o.data.prt.is_baked for o in objects):
        return
    restore(list(views(bpy.context)))


def register() -> None:
    bpy.app.handlers.undo_post.append(restore_after_undo)


def unregister() -> None:
    if restore_after_undo in bpy.app.handlers.undo_post:
        bpy.app.handlers.undo_post.remove(restore_after_undo)
    _saved.clear()
    _shown_for.clear()
