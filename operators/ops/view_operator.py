"""``bpy.ops.prt.view``: baked meshes, or a .glb, in PRT Bake's browser viewer, served
from inside the extension on this computer only (``viewer_server``: the rules).

With no file path it exports what ``bpy.ops.prt.export_gltf`` would (the selected baked
meshes, or with none selected every visible baked one) with their transfer, since the
viewer relights from it, to a .glb in a temporary folder of this session; with a path it
serves that .glb as it is (nothing written). Then it opens the page in the system's
browser, or, in the background or with ``open_browser`` off, only reports its URL. The
temporary folder and the server go when Blender quits or the add-on is unregistered.
"""

import atexit
import pathlib
import shutil
import tempfile
import webbrowser

import bpy
from bpy.props import BoolProperty, StringProperty

from ...prt import gltf
from ..data.baked import object_mode_poll
from ..viewer import viewer_server

_temporary: list[pathlib.Path] = []  # this session's folder for the exports viewed


class ViewError(Exception):
    """Nothing can be viewed; the message says what is wrong and what to do."""


def given_glb(filepath: str) -> tuple[pathlib.Path, str]:
    """The .glb a user named (``//`` relative to the .blend) and a note when a viewer
    cannot relight it (no ``extras.prt``: exported without the transfer)."""
    path = pathlib.Path(bpy.path.abspath(filepath)).resolve()
    if path.suffix.lower() != ".glb":
        raise ViewError(f"{path}: not a .glb file; give a .glb exported by PRT Bake, or leave the path empty to "
                        "export and view the baked meshes")
    if not path.is_file():
        raise ViewError(f"{path}: no such file; give an existing .glb, or leave the path empty to export and view "
                        "the baked meshes")
    try:
        nodes = gltf.read_glb_json(str(path)).get("nodes", [])
    except (gltf.GltfError, OSError) as err:
        raise ViewError(f"{err}; give a .glb exported by PRT Bake") from err
    relit = any(gltf.EXTRAS_KEY in (n.get("extras") or {}) for n in nodes)
    note = "" if relit else (f"{path.name}: no PRT transfer in it, so the viewer shows its colours as baked and cannot "
                             "relight them; export with Include Transfer to relight")
    return path, note


def exported_glb() -> pathlib.Path:
    """The baked meshes exported with their transfer to this session's temporary .glb."""
    if not _temporary:
        _temporary.append(pathlib.Path(tempfile.mkdtemp(prefix="prt-view-")))
    path = _temporary[0] / "model.glb"
    try:
        bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True, use_selection=True)
    except RuntimeError as err:  # the export reported an error: its message, without Blender's "Error: "
        raise ViewError(str(err).strip().removeprefix("Error:").strip()) from err
    if not path.is_file():
        raise ViewError("The export wrote nothing to view; see its messages in the Info editor")
    return path


class PRT_OT_view(bpy.types.Operator):
    """Open baked meshes in PRT Bake's browser viewer, relit live from their transfer: the
    selected baked meshes (with none selected, every visible one) exported to a temporary
    .glb, or a .glb you give, served on this computer only (127.0.0.1) until 30 minutes
    without a request or Blender quits"""

    bl_idname = "prt.view"
    bl_label = "View in Browser"
    bl_options = {"REGISTER"}

    filepath: StringProperty(
        name="File", subtype="FILE_PATH", default="", options={"SKIP_SAVE"},  # the panel's button: always an export
        description="A .glb to view as it is; empty: export the selected baked meshes (or, with none selected, "
                    "every visible baked mesh) with their transfer to a temporary .glb and view that",
    )
    open_browser: BoolProperty(
        name="Open Browser", default=True, options={"SKIP_SAVE"},
        description="Open the page in the system's web browser; off, or in the background, only report its URL",
    )

    @classmethod
    def poll(cls, context):
        return object_mode_poll(cls, context, "view in the browser")

    def execute(self, context):
        try:
            path, note = given_glb(self.filepath) if self.filepath else (exported_glb(), "")
            server = viewer_server.view(path)
        except (ViewError, viewer_server.ViewerServerError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        if note:
            self.report({"WARNING"}, note)
        url = server.url
        self.report({"INFO"}, f"PRT viewer: {url} (stops after {server.idle_seconds / 60:g} min idle)")
        if self.open_browser and not bpy.app.background and not webbrowser.open(url):
            self.report({"WARNING"}, f"No web browser could be opened: open {url} in one")
        return {"FINISHED"}


def _end_session() -> None:
    """Stop the server and remove the temporary exports."""
    viewer_server.stop()
    while _temporary:
        shutil.rmtree(_temporary.pop(), ignore_errors=True)


CLASSES = (PRT_OT_view,)


def register():
    atexit.register(_end_session)


def unregister():
    atexit.unregister(_end_session)
    _end_session()
