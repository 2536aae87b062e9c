"""The words every layer reports in: a ``Problem`` with a ``Kind``, the object's name and
a sentence for the user. Code decides on the kind; only people read the text.

The floor of the Blender layer: every module may import it, and it imports nothing of
ours.
"""

import dataclasses
import enum


class Kind(enum.Enum):
    """Why an object, or the lighting, stops a relight, a bake or an export."""

    EDIT_MODE = "edit mode"          # the mesh is being edited
    LINKED = "linked"                # the mesh (or object) comes from a library
    COLOR_TARGET = "color target"    # a user attribute named like the colours, of another type
    UNBAKED = "unbaked"              # no bake on the mesh
    STALE = "stale"                  # the mesh changed since its bake
    MISSING_TRANSFER = "missing transfer"  # a _prt_ attribute is gone
    BAD_MATRIX = "bad matrix"        # the object's matrix is singular
    SHARED_MESH = "shared mesh"      # users of one mesh turned differently (a warning)
    RESHAPED = "reshaped"            # modifiers, shape keys or non-uniform scale changed since the bake (a warning)
    MOVED = "moved"                  # what it was baked with moved against it, not followed (a warning)
    HIDDEN = "hidden"                # what it was baked with is hidden: its shadow stays (a warning)
    AMONG = "among"                  # a mesh not baked with it now stands among its group (a warning)
    PROPERTY_CLASH = "property clash"  # a custom property where the export writes its own
    BAD_PIXELS = "bad pixels"        # the lighting image was mended where it matters (a warning)
    LIGHTING = "lighting"            # the scene's lighting cannot be read
    NO_SHADOWS = "no shadows"        # the objects baked with it are gone: its bright lights cast no shadow
    LAMP_BOUNCE = "lamp bounce"      # the bake's bounce paths are gone (file reopened): lamps' bounces from the SH
    FAILED = "failed"                # a relight raised (a bug): the traceback is the text


@dataclasses.dataclass(frozen=True)
class Problem:
    """One problem: its kind, the object it concerns ('' for the lighting) and the text
    reported to the user."""

    kind: Kind
    name: str
    text: str

    def __str__(self) -> str:
        return self.text
