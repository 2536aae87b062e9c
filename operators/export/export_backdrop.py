"""The export's *Include HDRI Backdrop*: the image the scene's PRT light is read
from, carried in the .glb for a viewer to show behind the mesh.

``prepare(scene, ...)``: the PRT light's image (the World's Environment Texture, or the
Image source) as ``operators.data.lighting`` reads it, in its units (the World's Background
Strength and the PRT strength times its pixels: the radiance the light's rows hold, before
the ringing window), made at most ``prt.rgbe.MAX_WIDTH`` x ``MAX_HEIGHT`` by area averages
and encoded as Radiance RGBE (``prt.rgbe``); a Backdrop, or None with a note for a World of
one flat colour (nothing to show but that colour); a World Cycles renders (not one image)
gives what the camera sees of it, rendered (``world_render``, CAMERA rays); refused
without the transfer. ``add_to(document, binary, backdrop)``
appends the .hdr to the BIN chunk as a buffer view (``prt.gltf_texels.rewrite_glb``) and
points every PRT node's ``extras.prt.backdrop`` at it (``prt.gltf.backdrop_block``).
"""

import dataclasses

import numpy as np

from ...prt import gltf, gltf_texels, rgbe
from ..data import lighting, world_parts, world_render


@dataclasses.dataclass(frozen=True)
class Backdrop:
    """The backdrop as the file carries it: ``hdr`` the .hdr file's bytes, ``width`` x
    ``height`` its size, ``rotation`` the PRT light's Euler XYZ (radians), ``mapping``
    the World Mapping's lookup rotation (3x3), ``image`` the image's name."""

    hdr: bytes
    width: int
    height: int
    rotation: tuple
    mapping: np.ndarray
    image: str

    def describe(self) -> str:
        """Its size in the file, e.g. "backdrop: 1024 x 512 Radiance HDR, 2.0 MiB"."""
        return f"backdrop: {self.width} x {self.height} Radiance HDR, {len(self.hdr) / 2 ** 20:.1f} MiB"


def prepare(scene, include_backdrop: bool, include_transfer: bool, notes: list):
    """The scene's PRT light image as the file's Backdrop, if ``include_backdrop``; None
    where it is not asked for, or where the light has no image (a note in ``notes`` says
    so). GltfError, before anything is written, when it is asked for without the transfer."""
    if not include_backdrop:
        return None
    if not include_transfer:
        raise gltf.GltfError("Include HDRI Backdrop needs Include Transfer (the viewer finds the backdrop in the "
                             "node's extras, which only the transfer's export writes); turn both on. Nothing was "
                             "written")
    settings = scene.prt
    if settings.light_source == "IMAGE":
        image, strength, mapping = settings.image, 1.0, np.eye(3)
    else:
        graph = lighting.read_world(scene.world)
        image, strength, mapping = graph.image, graph.strength, graph.lookup_rotation
        if graph.rendered is not None:
            return _rendered(scene, graph.rendered, notes)
    if image is None:
        notes.append("Include HDRI Backdrop: the light is one flat colour, with no image to show; the file carries no "
                     "backdrop (a viewer's neutral or SH sky backdrop shows it)")
        return None
    small = rgbe.downsized(lighting.image_pixels(image)) * np.float32(strength * settings.strength)
    return Backdrop(rgbe.encode(small), small.shape[1], small.shape[0], tuple(settings.rotation),
                    np.asarray(mapping, dtype=np.float64), image.name)


BACKDROP_SAMPLES = 16  # per pixel of a rendered World's backdrop: as its light's render


def _rendered(scene, world, notes: list) -> Backdrop:
    """The backdrop of a World Cycles renders (not one image): what the camera sees of
    it (a Light Path World's camera branch), rendered at the backdrop's full size, in
    world space (no Mapping turn: the render holds it)."""
    try:
        scripts = lighting.check_scripts(scene, world)
    except lighting.LightingError as err:
        raise gltf.GltfError(f"Include HDRI Backdrop: {err}. Nothing was written") from err
    spec = world_render.job_spec(world_parts.whole(lighting.output_node_name(world)), rays="CAMERA",
                                 osl=bool(scripts))
    try:
        rendered, _ = world_render.cached_render(world, rgbe.MAX_WIDTH, BACKDROP_SAMPLES, spec, wait=True)
    except world_render.WorldRenderError as err:
        raise gltf.GltfError(f"Include HDRI Backdrop: {err}; turn the backdrop off to export without it. "
                             "Nothing was written") from err
    notes.append(f"Include HDRI Backdrop: World '{world.name}' as the camera sees it, rendered by Cycles "
                 f"({rgbe.MAX_WIDTH} x {rgbe.MAX_WIDTH // 2}, {BACKDROP_SAMPLES} samples, {rendered.seconds:.1f} s)")
    pixels = rendered.pixels[0] * np.float32(scene.prt.strength)  # already the backdrop's size
    return Backdrop(rgbe.encode(pixels), pixels.shape[1], pixels.shape[0], tuple(scene.prt.rotation), np.eye(3),
                    world.name)


def add_to(document: dict, binary: bytearray, backdrop: Backdrop) -> None:
    """The backdrop's .hdr appended to ``binary`` (buffer 0) as a buffer view, named by
    every PRT node's ``extras.prt.backdrop``. In place."""
    view = gltf_texels.append_view(document, binary, backdrop.hdr)
    block = gltf.backdrop_block(view, backdrop.width, backdrop.height, backdrop.rotation, backdrop.mapping)
    for _, prt in _prt_extras(document):
        prt["backdrop"] = block


def missing(document: dict, backdrop: Backdrop | None) -> str:
    """What the written ``document`` lacks of ``backdrop`` ('' if nothing, or no backdrop)."""
    if backdrop is None:
        return ""
    views = document.get("bufferViews", [])
    for node, prt in _prt_extras(document):
        index = (prt.get("backdrop") or {}).get("bufferView", -1)
        if not 0 <= index < len(views) or views[index].get("byteLength") != len(backdrop.hdr):
            return f"the backdrop of {node.get('name')}"
    return ""


def _prt_extras(document: dict) -> list:
    """(node, its ``extras.prt``) of every node carrying PRT Bake's block."""
    found = [(n, n.get("extras", {}).get(gltf.EXTRAS_KEY)) for n in document.get("nodes", [])]
    return [(n, prt) for n, prt in found if isinstance(prt, dict) and prt.get("format") == gltf.FORMAT]

