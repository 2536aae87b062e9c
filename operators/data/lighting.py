"""World-space SH lighting from the scene: the World's node graph or a chosen image.

What Cycles sees through ``World -> Background(Color, Strength) <- Environment Texture
<- Mapping``: radiance f(R w) for a Mapping of type Point/Vector/Normal with Rotation R
(the image's function turned by R^T), f(R^T w) for type Texture. The panel's own
rotation (``Scene.prt.rotation``, same meaning) applies on top of the World's Mapping.
``scene_light`` returns a ``SceneLight``: the coefficients (order**2, 3), radiance,
world space, with where they came from and what was mended on the way.
"""

import dataclasses
import functools
import math
import os

import bpy
import numpy as np

from ...prt import envmap, frames, lights, relight, sh
from .. import versions
from ..problems import Kind, Problem
from . import lamp_light, world_parts, world_render


class LightingError(ValueError):
    """The scene's lighting cannot be read; the message says what to do."""


class _NotOneTexture(LightingError):
    """The World is more than one Environment Texture (or a colour) behind a Background:
    Cycles renders it (``world_render``). The message says why, in words."""


_LINEAR_SPACES = {"Linear Rec.709", "Linear", "Non-Color", "Raw", "Linear CIE-XYZ E", "scene_linear"}
_projection_cache: dict = {}
_last_light: dict = {}  # scene pointer -> [light, its negative share or None]
_last_lights: dict = {}  # scene pointer -> SceneLight.describe() of the last light read
_CACHE_LIMIT = 16


# ------------------------------------------------------------------------------ images

def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def image_pixels(image) -> np.ndarray:
    """(H, W, 3) float32 linear radiance of a Blender image, row 0 at the bottom."""
    width, height = image.size[0], image.size[1]
    if width == 0 or height == 0 or not image.has_data and not _try_load(image):
        raise LightingError(f"Image '{image.name}' has no pixels (is its file '{image.filepath}' missing?); "
                            "open an existing HDRI")
    channels = image.channels
    flat = np.empty(width * height * channels, dtype=np.float32)
    image.pixels.foreach_get(flat)
    pix = flat.reshape(height, width, channels)
    rgb = pix[:, :, :3] if channels >= 3 else np.repeat(pix[:, :, :1], 3, axis=2)
    if not image.is_float:
        space = image.colorspace_settings.name
        if space == "sRGB":
            rgb = _srgb_to_linear(rgb.astype(np.float64)).astype(np.float32)
        elif space not in _LINEAR_SPACES:
            raise LightingError(f"Image '{image.name}' is 8-bit in colour space '{space}', which PRT Bake does "
                                "not decode; set it to sRGB or Linear Rec.709, or use an HDR (EXR, HDR) image")
    return rgb


def _try_load(image) -> bool:
    try:
        image.reload()
    except RuntimeError:
        return False
    return bool(image.has_data) and image.size[0] > 0


def _file_stamp(image):
    """Modification time of the image's file, so a file changed on disk re-projects."""
    if image.packed_file is not None or image.source != "FILE":
        return None
    try:
        return os.stat(bpy.path.abspath(image.filepath, library=image.library)).st_mtime_ns
    except OSError:
        return None


def _image_key(image, order: int, max_lights: int) -> tuple:
    """What a projection of ``image`` depends on: the image, its file and its state."""
    return (image.name_full, image.filepath_raw, image.source, image.colorspace_settings.name,
            _file_stamp(image), tuple(image.size), image.is_dirty, order, max_lights)


def project_image(image, order: int, max_lights: int = 0) -> tuple[np.ndarray, envmap.Mended, tuple]:
    """SH coefficients (order**2, 3) of an equirect image, what was mended on the way,
    and up to ``max_lights`` bright lights taken out first (``prt.lights``; the
    coefficients are then the residual's), in the image's frame; cached per (image,
    file, size, order, max_lights)."""
    key = _image_key(image, order, max_lights)
    hit = _projection_cache.get(key)
    if hit is None:
        hit = _projected(image_pixels(image), order, max_lights)
        if len(_projection_cache) >= _CACHE_LIMIT:
            _projection_cache.clear()
        _projection_cache[key] = hit
    return hit[0].copy(), hit[1], hit[2]


def _projected(pixels: np.ndarray, order: int, max_lights: int) -> tuple:
    """(coefficients, mended, found lights) of an equirect image's ``pixels``."""
    # An 8K HDRI holds far more than order**2 coefficients can: reduce it first (exact
    # area weights, power kept), so projecting never needs gigabytes.
    small, mended = envmap.reduce_equirect(pixels, max(512, 64 * order), return_mended=True)
    found: tuple = ()
    if max_lights:
        extraction = lights.extract(small, max_lights)
        small, found, mended = extraction.residual, extraction.lights, mended.combined(extraction.mended)
    coeffs, more = envmap.project_equirect(small, order, return_mended=True)
    return coeffs, mended.combined(more), found


# ------------------------------------------------------------------------ world graph

class _WorldGraph:
    """What the World's node graph amounts to: an image (or a uniform colour), the
    rotation its Mapping applies to lookups, and a strength; or, for any other World,
    ``rendered`` (the World, to render as Cycles shades it) and ``why`` (in words)."""

    def __init__(self, image=None, color=(0.0, 0.0, 0.0), lookup_rotation=None, strength=1.0, rendered=None,
                 why=""):
        self.image = image
        self.rendered, self.why = rendered, why
        self.color = np.asarray(color, dtype=np.float64)
        self.lookup_rotation = np.eye(3) if lookup_rotation is None else lookup_rotation
        self.strength = float(strength)


def _linked_node(socket):
    """The node feeding ``socket`` (through reroutes), or None if it is unlinked."""
    while socket.is_linked and socket.links:
        link = socket.links[0]
        if getattr(link, "is_muted", False) or not link.is_valid:
            raise LightingError(f"The link into '{socket.node.name}' is muted or invalid; "
                                "PRT Bake reads only live links (unmute or remove it)")
        node = link.from_node
        if node.bl_idname != "NodeReroute":
            if node.mute:
                raise LightingError(f"The World node '{node.name}' is muted; unmute or remove it")
            return node
        socket = node.inputs[0]
    return None


def _output_node(tree):
    outputs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld"]
    active = [n for n in outputs if n.is_active_output]
    return (active or outputs or [None])[0]


def _fixed_input(node, name):
    socket = node.inputs.get(name)
    if socket is None:
        return None
    if socket.is_linked:
        raise _NotOneTexture(f"its {node.bl_idname.removeprefix('ShaderNode')} node '{node.name}' has a linked "
                             f"{name}")
    return np.array(tuple(socket.default_value), dtype=np.float64)


def mapping_rotation(node) -> np.ndarray:
    """Rotation a Mapping node applies to the lookup direction. Only a pure rotation of
    the view direction is a turned environment: scale, location (for Point and Texture
    types) and an unconnected input (Cycles then maps the zero vector) are refused."""
    scale = _fixed_input(node, "Scale")
    if scale is not None and not np.allclose(scale, 1.0):
        shown = tuple(float(x) for x in np.round(scale, 3))
        raise _NotOneTexture(f"its Mapping node '{node.name}' scales (Scale {shown}), which no turn of the image is")
    location = _fixed_input(node, "Location")
    if location is not None and node.vector_type in ("POINT", "TEXTURE") and not np.allclose(location, 0.0):
        raise _NotOneTexture(f"its Mapping node '{node.name}' has a Location")
    source = _linked_node(node.inputs["Vector"])
    if source is None:
        raise _NotOneTexture(f"its Mapping node '{node.name}' has no Vector input (Cycles maps a constant)")
    _check_coordinates(source, node.name)
    r = frames.euler_xyz(tuple(_fixed_input(node, "Rotation")))
    return r.T if node.vector_type == "TEXTURE" else r


def _check_coordinates(node, consumer):
    """The view direction in a World: Texture Coordinate's Generated output."""
    link = next((l for out in node.outputs for l in out.links if l.to_node.name == consumer), None)
    if node.bl_idname != "ShaderNodeTexCoord" or (link is not None and link.from_socket.name != "Generated"):
        raise _NotOneTexture(f"'{consumer}' reads its vector from '{node.name}', not Texture Coordinate > "
                             "Generated (the view direction)")


def _environment_light(env, strength) -> _WorldGraph:
    if env.image is None:
        raise LightingError(f"The World's Environment Texture '{env.name}' has no image; open an HDRI in it")
    if env.projection != "EQUIRECTANGULAR":
        raise _NotOneTexture(f"its Environment Texture '{env.name}' uses the {env.projection} projection")
    rotation = None
    vec = _linked_node(env.inputs["Vector"])
    if vec is not None and vec.bl_idname == "ShaderNodeMapping":
        rotation = mapping_rotation(vec)
    elif vec is not None:
        _check_coordinates(vec, env.name)
    return _WorldGraph(image=env.image, lookup_rotation=rotation, strength=strength)


def read_world(world) -> _WorldGraph:
    """Interpret a World: Background fed by an Environment Texture, or a plain colour,
    read directly; any other node tree, to be rendered (``_WorldGraph.rendered``)."""
    if world is None:
        raise LightingError("The scene has no World; add one, or set the PRT light source to Image")
    try:
        return _read_direct(world)
    except _NotOneTexture as err:
        return _WorldGraph(rendered=world, why=str(err))


def _read_direct(world) -> _WorldGraph:
    """``read_world`` of a World that is one Environment Texture or a colour;
    _NotOneTexture for any other."""
    tree = world.node_tree if versions.uses_nodes(world) else None
    if tree is None:
        return _WorldGraph(color=tuple(world.color))
    out = _output_node(tree)
    bg = _linked_node(out.inputs["Surface"]) if out is not None else None
    if bg is None:
        raise LightingError(f"World '{world.name}' has no Background connected to its output; "
                            "connect one, or set the PRT light source to Image")
    if bg.bl_idname != "ShaderNodeBackground":
        raise _NotOneTexture(f"its output is a {bg.bl_idname.removeprefix('ShaderNode')} node, not one Background")
    strength_socket = bg.inputs["Strength"]
    if strength_socket.is_linked:
        raise _NotOneTexture("its Background's Strength is linked")
    strength = strength_socket.default_value
    src = _linked_node(bg.inputs["Color"])
    if src is None:
        return _WorldGraph(color=tuple(bg.inputs["Color"].default_value)[:3], strength=strength)
    if src.bl_idname != "ShaderNodeTexEnvironment":
        raise _NotOneTexture(f"its Background's colour comes from '{src.name}' ({src.bl_idname})")
    return _environment_light(src, strength)


# ----------------------------------------------------------------------------- public

def _uniform(color, order) -> np.ndarray:
    light = np.zeros((order * order, 3))
    light[0] = np.asarray(color, dtype=np.float64)[:3] * np.sqrt(4.0 * np.pi)
    return light


@dataclasses.dataclass(frozen=True)
class BrightLight:
    """A directional light of the scene, world space: taken out of the HDRI or a Sun
    lamp. ``direction`` (3,) unit toward it; ``irradiance`` (3,) RGB, what a surface
    facing it receives (W/m^2 for a lamp, the HDRI's units times the strengths for an
    extracted one); ``angle`` its angular diameter (radians); ``share`` of the HDRI's
    light (0 for a lamp); ``source`` what it is, in words."""

    direction: np.ndarray
    irradiance: np.ndarray
    angle: float
    share: float
    source: str
    lamp: str = ""  # the Sun lamp's object name ('' for a light of the HDRI)

    def directional(self) -> relight.DirectionalLight:
        return relight.DirectionalLight(self.direction, self.irradiance)


@dataclasses.dataclass(frozen=True)
class SceneLight:
    """The scene's light as PRT sees it.

    ``unturned`` (order**2, 3) SH radiance in the image's own frame, strength and
    window applied, exposure not, without the bright ``lights`` (extracted from the
    HDRI, and Sun lamps, world space); ``frame`` (3x3) turns it into world space
    (Blender's axes): the World's Mapping and the panel's rotation, which the relight
    composes with each object's own turn (``relight.relit_colors(light_frame=)``), so
    the light is turned once per object; ``coefficients`` the world-space radiance;
    ``source`` the PRT light source ("WORLD" or "IMAGE"); ``image`` the name of the
    image lit by ('' for a uniform colour); ``mended`` what the image's projection had
    to mend."""

    unturned: np.ndarray
    source: str
    image: str = ""
    mended: envmap.Mended = envmap.Mended()
    lights: tuple[BrightLight, ...] = ()
    frame: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    lamps: tuple = ()  # prt.lamps.Lamp: Point, Spot and Area lamps, world space
    max_lamps: int = lamp_light.MAX_LAMPS  # lamps lit exactly per object; the rest through SH probes
    path: str = ""  # how the light was read, in words: the image directly, or the World rendered, and why

    @functools.cached_property
    def coefficients(self) -> np.ndarray:
        """(order**2, 3) SH radiance, world space: ``unturned`` turned by ``frame``."""
        return sh.rotate(self.unturned, self.frame)

    def problem(self):
        """A BAD_PIXELS warning where mending changed the light enough to matter
        (``envmap.Mended.matters``), else None."""
        if not self.mended.matters():
            return None
        return Problem(Kind.BAD_PIXELS, "", f"Lighting '{self.image}': {self.mended.describe()}")

    def describe(self) -> str:
        """What bright lights were found, in words ('' if none), e.g. "'sunrise.exr': 1
        light, 57 % of the light, 3.8 degrees; Sun lamp 'Sun': 3 W/m^2"."""
        parts = []
        taken = [light for light in self.lights if not light.lamp]
        if taken:
            sizes = ", ".join(f"{math.degrees(light.angle):.1f}" for light in taken)
            share = sum(light.share for light in taken)
            parts.append(f"'{self.image}': {len(taken)} light{'s' if len(taken) != 1 else ''}, "
                         f"{100.0 * share:.0f} % of the light, {sizes} degrees")
        parts += [light.source for light in self.lights if light.lamp]
        if self.lamps:
            parts.append(lamp_light.describe(self.lamps))
        return "; ".join(parts)


def scene_light(scene, order: int, wait: bool = True) -> SceneLight:
    """World-space lighting for ``scene`` as its PRT settings choose. A World to render
    (``world_render``) is waited for, unless ``wait`` is False in a UI session (the live
    relight): then the last light of the same order is the first answer while it renders."""
    light = _scene_light(scene, order, wait)
    _last_lights[scene.as_pointer()] = light.describe()
    return light


def forget_scenes() -> None:
    """Drop what the panel shows of each scene's last light (a file was opened: its
    scenes are new, whatever their addresses)."""
    _last_light.clear()
    _last_lights.clear()


def flat_world_note(scene) -> str:
    """What the panel says when the light is the World and the World is one flat colour
    ('' otherwise, or when the World cannot be read: the relight says why)."""
    settings = scene.prt
    if settings.light_source != "WORLD":
        return ""
    try:
        graph = read_world(scene.world)
    except LightingError:
        return ""
    if graph.image is not None or graph.rendered is not None:
        return ""
    return "The World is one flat colour: turning it changes nothing"


def cached_lights_text(scene) -> str | None:
    """What bright lights the last light read for ``scene`` had, in words (None before
    any read): for the panel's draw, which must not project."""
    return _last_lights.get(scene.as_pointer())


def _scene_light(scene, order: int, wait: bool = True) -> SceneLight:
    order = sh.check_order(order)
    settings = scene.prt
    panel_rotation = frames.euler_xyz(tuple(settings.rotation))
    if settings.light_source == "IMAGE":
        if settings.image is None:
            raise LightingError("The PRT light source is Image but no image is chosen; pick an HDRI")
        wl = _WorldGraph(image=settings.image)
    else:
        wl = read_world(scene.world)
    strength = wl.strength * settings.strength
    lamps = sun_lamps(scene) if settings.use_sun_lamps else ()
    near = lamp_light.scene_lamps(scene) if settings.use_sun_lamps else ()
    if settings.light_source == "WORLD" and not _lights_diffuse(scene.world):
        return SceneLight(np.zeros((order * order, 3)), "WORLD", scene.world.name, lights=lamps, lamps=near,
                          max_lamps=settings.max_lamps,
                          path=f"World '{scene.world.name}' is hidden from diffuse rays (World Properties > Settings "
                               "> Ray Visibility > Diffuse), so, as in Cycles, it lights nothing; only lamps light "
                               "the scene")
    if wl.rendered is not None:
        return _rendered_light(scene, wl, order, strength, lamps, near, wait)
    if wl.image is None:
        return SceneLight(_uniform(wl.color, order) * strength, settings.light_source, lights=lamps, lamps=near,
                          max_lamps=settings.max_lamps, path="the World's colour")
    coeffs, mended, found = _windowed_image(wl.image, order, settings, strength)
    # The scene shows f(R w) with R the lookup rotation: the image turned by R^T, so a
    # light at d in the image is at R^T d in the world.
    to_world = (wl.lookup_rotation @ panel_rotation).T
    extracted = tuple(BrightLight(to_world @ f.direction, f.irradiance * strength, f.angle, f.share,
                                  f"a light of '{wl.image.name}'") for f in found)
    path = (f"the image '{wl.image.name}'" if settings.light_source == "IMAGE" else
            f"the World's Environment Texture '{wl.image.name}', read directly (one image: no render needed)")
    light = SceneLight(coeffs, settings.light_source, wl.image.name, mended, extracted + lamps, to_world, near,
                       settings.max_lamps, path)
    _last_light[scene.as_pointer()] = [light, None]
    return light


def _lights_diffuse(world) -> bool:
    """Whether Cycles gives diffuse rays the World's light (its Ray Visibility)."""
    visibility = getattr(world, "cycles_visibility", None)
    return visibility is None or bool(visibility.diffuse)


RENDER_SAMPLES = 16  # per pixel of a World's render: its SH within 0.11 % of the image's at order 6
WAIT_FOR_RENDERS = None  # None: the live relight waits for a World's render in the background only (tests set it)


def render_width(order: int) -> int:
    """The width of a World's equirectangular render for ``order`` bands (height half of
    it): as an HDRI is reduced before its projection, 512 up to order 8."""
    return max(512, 64 * order)


def _rendered_light(scene, wl, order: int, strength: float, lamps, near, wait: bool) -> SceneLight:
    """A World rendered as the diffuse rays see it (``world_render``), in the parts that
    turn on their own (``world_parts``), each lit as an HDRI of its pixels is:
    projected, windowed, its bright lights taken out at the size its close-up measured,
    then turned by the rotation it shows now and weighted."""
    settings, world = scene.prt, wl.rendered
    width = render_width(order)
    parts = split_world(world)
    scripts = check_scripts(scene, world)
    previous = (_last_light.get(scene.as_pointer()) or [None])[0]
    # In a UI session a render would hold the interface for its seconds: the last light
    # is the first answer, and the render, beside the session, relights when it is in.
    in_background = bpy.app.background if WAIT_FOR_RENDERS is None else WAIT_FOR_RENDERS
    wait = wait or in_background or previous is None or previous.unturned.shape[0] != order * order
    spec = world_render.job_spec(parts, osl=bool(scripts))
    try:
        got = world_render.cached_render(world, width, RENDER_SAMPLES, spec, wait=wait)
    except world_render.WorldRenderError as err:
        raise LightingError(f"{err}; set the PRT light source to Image to light by an HDRI instead") from err
    if got is None:
        return dataclasses.replace(previous, path=f"{previous.path} (World '{world.name}' is rendering anew; "
                                                  "this light until it is in)")
    rendered, key = got
    coeffs, mended, extracted, total = np.zeros((order * order, 3)), envmap.Mended(), [], 0.0
    for index, part in enumerate(parts.parts):
        part_coeffs, part_mended, found, part_total = _rendered_part(rendered, key, index, order, settings, strength)
        turn = part.lookup.T  # the part shows f(lookup d): its render turned by lookup^T
        coeffs += part.weight * sh.rotate(part_coeffs, turn)
        mended = mended.combined(part_mended)
        total += part.weight * part_total
        extracted += [(turn @ direction, irradiance * part.weight, angle) for direction, irradiance, angle in found]
    coeffs = _at_most(extracted, coeffs, settings, order)
    coeffs.setflags(write=False)
    to_world = frames.euler_xyz(tuple(settings.rotation)).T  # the render is in world space
    lights_found = tuple(BrightLight(to_world @ d, e, a, _luminance(e) / total if total > 0.0 else 0.0,
                                     f"a light of World '{world.name}'") for d, e, a in extracted)
    light = SceneLight(coeffs, settings.light_source, world.name, mended, lights_found + lamps, to_world, near,
                       settings.max_lamps, _rendered_path(world, wl.why, parts, width, rendered))
    _last_light[scene.as_pointer()] = [light, None]
    return light


def split_world(world):
    """``world_parts.split`` of a World to render, its Mappings read as the direct path
    reads them (``mapping_rotation``)."""
    return world_parts.split(world, _output_node(world.node_tree), _mapping_lookup)


def _mapping_lookup(node):
    """``mapping_rotation`` of a Mapping node, or None where it is no pure rotation of
    the Generated coordinate."""
    try:
        return mapping_rotation(node)
    except LightingError:
        return None


def _rendered_part(rendered, key, index: int, order: int, settings, strength: float) -> tuple:
    """(coefficients windowed and scaled, mended, [(direction, irradiance, angle)], the
    luminance of all its light, radiance x sr) of part ``index`` of a World's render, in
    the part's frame at rest: kept with the render (a turn reuses it). A light found
    where a close-up measured a spot takes that spot's size."""
    max_lights = settings.max_lights if settings.light_extraction == "AUTO" else 0
    cache_key = ("world", key, index, order, max_lights, settings.window, float(settings.window_strength), strength)
    hit = _windowed_cache.get(cache_key)
    if hit is None:
        if len(_windowed_cache) >= _CACHE_LIMIT:
            _windowed_cache.clear()
        pixels = rendered.pixels[index]
        coeffs, mended, found = _windowed(_projected(pixels, order, max_lights), order, settings, strength)
        spots = rendered.spots_of(index)
        step = 2.0 * math.pi / pixels.shape[1]
        found = tuple((f.direction, f.irradiance * strength, _spot_size(f, spots, step)) for f in found)
        rows = pixels.astype(np.float64).sum(axis=1) @ lights.LUMINANCE  # each row's luminance
        total = float(envmap.row_solid_angles(*pixels.shape[:2]) @ rows) * strength
        hit = _windowed_cache[cache_key] = coeffs, mended, found, total
    return hit


def _spot_size(found, spots, step: float) -> float:
    """The angular diameter of the close-up's spot nearest the light ``found``, where the
    light is that spot (its centre within its radius and two pixels, ``step`` radians
    each, and the light no wider than the spot and three pixels); else the light's own
    size from the panorama."""
    if not spots:
        return found.angle
    direction, angle = max(spots, key=lambda spot: float(np.dot(spot[0], found.direction)))
    apart = math.acos(min(1.0, float(np.dot(direction, found.direction))))
    if angle > 0.0 and apart < angle / 2.0 + 2.0 * step and found.angle < angle + 3.0 * step:
        return angle
    return found.angle


def _luminance(irradiance) -> float:
    return float(np.dot(np.asarray(irradiance, dtype=np.float64)[:3], lights.LUMINANCE))


def _at_most(extracted: list, coeffs: np.ndarray, settings, order: int) -> np.ndarray:
    """The brightest ``max_lights`` of the parts' lights kept in ``extracted`` (in
    place); each light beyond them put back into the SH ``coeffs`` (a direction's
    radiance, windowed as the rest): the World has no more lights than one image would."""
    extracted.sort(key=lambda light: -_luminance(light[1]))
    extra = extracted[settings.max_lights:] if settings.light_extraction == "AUTO" else []
    del extracted[len(extracted) - len(extra):]
    if not extra:
        return coeffs
    directions = np.array([light[0] for light in extra])
    irradiance = np.array([light[1] for light in extra], dtype=np.float64)
    window = sh.per_coefficient(window_factors(settings, order), order)[:, None]
    return coeffs + (sh.basis(directions, order).T @ irradiance) * window


def _rendered_path(world, why: str, parts, width: int, rendered) -> str:
    """How a rendered World's light was made, in words, for the report."""
    turning = parts.describe()
    count = len(parts.parts)
    turns = "" if not turning else (f"; in {count} parts, " if count > 1 else "; ") + (
        f"rendered at rest and turned as the World shows it ({turning}), so a turn renders nothing")
    return (f"World '{world.name}' rendered by Cycles as the diffuse rays see it, since {why}: "
            f"{width} x {width // 2} pixels, {RENDER_SAMPLES} samples, {rendered.seconds:.1f} s{turns}"
            f"{_dark_words(world, rendered.pixels)}")


def output_node_name(world) -> str:
    """The name of ``world``'s active World Output ('' without one)."""
    node = _output_node(world.node_tree) if world.node_tree is not None else None
    return node.name if node is not None else ""


def osl_on(scene) -> bool:
    """Whether Cycles runs Open Shading Language for ``scene`` (its Script nodes)."""
    cycles = getattr(scene, "cycles", None)
    return bool(getattr(cycles, "shading_system", False))


def check_scripts(scene, world) -> list:
    """The OSL Script nodes feeding ``world``'s output (names; inside its groups too);
    LightingError where there are some and Cycles' OSL is off: said plainly (Cycles
    would light by nothing from them)."""
    output = _output_node(world.node_tree) if world.node_tree is not None else None
    feeding = world_parts.upstream(output) if output is not None else []
    scripts = [n.name for n in feeding if n.bl_idname == "ShaderNodeScript" and not n.mute]
    scripts += [name for n in feeding if n.bl_idname == "ShaderNodeGroup" and n.node_tree is not None
                for name in world_render.tree_nodes_of(n.node_tree, "ShaderNodeScript")]
    if scripts and not osl_on(scene):
        raise LightingError(f"World '{world.name}' has the OSL Script node '{scripts[0]}', which Cycles runs only "
                            "with Open Shading Language on (Render Properties > Shading System > Open Shading "
                            "Language, CPU device); turn it on, or set the PRT light source to Image")
    return scripts


def _dark_words(world, pixels) -> str:
    """What the report adds where the World gives the rays that light the scene no
    light ('' where it gives some)."""
    if np.any(pixels):
        return ""
    why = (" (only the camera sees it, through its Light Path node)"
           if world_render.nodes_of(world, "ShaderNodeLightPath") else "")
    return f"; it gives the rays that light the scene no light{why}, so only lamps light them"


_windowed_cache: dict = {}


def _windowed_image(image, order: int, settings, strength: float):
    """``project_image`` with the window and strength applied, in the image's frame:
    (coefficients, mended, found lights), kept until the image, its projection's inputs,
    the window or the strength change (not the rotation: a turn reuses it)."""
    max_lights = settings.max_lights if settings.light_extraction == "AUTO" else 0
    key = (_image_key(image, order, max_lights), settings.window, float(settings.window_strength), strength)
    hit = _windowed_cache.get(key)
    if hit is None:
        if len(_windowed_cache) >= _CACHE_LIMIT:
            _windowed_cache.clear()
        hit = _windowed_cache[key] = _windowed(project_image(image, order, max_lights), order, settings, strength)
    return hit


def _windowed(projected: tuple, order: int, settings, strength: float) -> tuple:
    """(coefficients windowed and scaled by ``strength``, mended, found lights) of a
    projection (``_projected``)."""
    coeffs, mended, found = projected
    coeffs = coeffs * sh.per_coefficient(window_factors(settings, order), order)[:, None] * strength
    coeffs.setflags(write=False)
    return coeffs, mended, found


def sun_lamps(scene) -> tuple[BrightLight, ...]:
    """The scene's visible Sun lamps: a lamp shines along its local -Z, so it lies
    toward +Z; irradiance = strength (W/m^2, Cycles' meaning) x colour (x its temperature's
    colour) x 2^exposure; a sun invisible to diffuse rays gives none."""
    found = []
    for obj in scene.objects:
        if obj.type != "LIGHT" or obj.data.type != "SUN" or not lamp_light.rendered(obj, scene):
            continue
        if not getattr(obj, "visible_diffuse", True):
            continue  # Cycles gives diffuse surfaces none of its light
        lamp = obj.data
        toward = np.array(obj.matrix_world.to_3x3(), dtype=np.float64) @ np.array([0.0, 0.0, 1.0])
        length = float(np.linalg.norm(toward))
        if not length > 0.0 or not math.isfinite(length):
            continue  # a lamp scaled to nothing points nowhere
        irradiance = lamp_light.emitted(lamp)
        found.append(BrightLight(toward / length, irradiance, float(lamp.angle), 0.0,
                                 f"Sun lamp '{obj.name}': {float(irradiance.max()):.3g} W/m^2", obj.name))
    return tuple(found)


def window_factors(settings, order: int) -> np.ndarray:
    """Per-band ringing window of the PRT settings: ``window_strength`` 1 is the
    window at its usual width (Hanning/Lanczos over ``order`` bands; Sloan's lambda
    0.01), smaller values are milder (wider windows, smaller lambda), 0 is none."""
    kind, strength = settings.window, float(settings.window_strength)
    if kind == "NONE" or strength <= 0.0:
        return np.ones(order)
    if kind == "SLOAN":
        return sh.window(order, "sloan", lam=0.01 * strength)
    return sh.window(order, kind.lower(), width=order / strength)


def cached_negative_share(scene):
    """``envmap.negative_share`` of the light last used for ``scene`` (None before any),
    computed once per light: cheap enough to call from a panel's draw."""
    last = _last_light.get(scene.as_pointer())
    if last is None:
        return None
    if last[1] is None:
        last[1] = envmap.negative_share(last[0].coefficients)
    return last[1]
