"""A Principled BSDF's inputs read for its diffuse weight (``prt.principled``), or why
Cycles' own bake must evaluate it.

The weight is computed here from plain values: every input that changes Cycles' DIFFUSE
COLOR pass (Metallic, Roughness, IOR, Transmission Weight, Specular IOR Level and Tint,
Coat Weight, Roughness, IOR and Tint, Subsurface Weight, the distribution) is read as
its value. Where one of them is linked (a texture, any node), or the material has what
the model leaves to Cycles (Sheen, Alpha below 1, a thin film, a Normal or Coat Normal
input that turns the shading normal off the view, a thin-walled subsurface), the whole
material goes through Cycles' bake (``textures.cycles_albedo``), which is exact and
slower; docs/baking.md has the figures that chose this. The other inputs (Emission,
Subsurface Radius, Scale, IOR and Anisotropy, Anisotropic, Diffuse Roughness,
dispersion) do not change the pass and may be anything.
"""

import dataclasses

from ...prt import principled
from .. import versions

_CUTOFF = 1e-5  # Cycles makes no layer weaker than this (CLOSURE_WEIGHT_CUTOFF)
_VALUES = {"Metallic": "metallic", "Roughness": "roughness", "IOR": "ior", "Transmission Weight": "transmission",
           "Specular IOR Level": "specular_ior_level", "Specular Tint": "specular_tint",
           "Coat Weight": "coat_weight", "Coat Roughness": "coat_roughness", "Coat IOR": "coat_ior",
           "Coat Tint": "coat_tint", "Subsurface Weight": "subsurface_weight"}
_CYCLES_ONLY = ("Alpha", "Sheen Weight", "Thin Film Thickness", "Normal", "Coat Normal", "Thin Wall")


@dataclasses.dataclass
class Reading:
    """A Principled BSDF read: its ``bsdf`` values and the ``generation`` of Cycles'
    model they are weighed by, or ``cycles`` (why only Cycles' bake can weigh it)."""

    bsdf: principled.Principled | None = None
    generation: str = principled.CYCLES_5_3
    cycles: str = ""


def _value(socket):
    value = socket.default_value
    return tuple(float(c) for c in value[:3]) if hasattr(value, "__len__") else float(value)


def _only_cycles(shader) -> str:
    """Why the model cannot weigh ``shader`` ('' if it can)."""
    inputs = shader.inputs
    linked = [name for name in (*_VALUES, *_CYCLES_ONLY) if name in inputs and inputs[name].is_linked]
    if linked:
        return f"its {', '.join(linked)} {'is' if len(linked) == 1 else 'are'} linked"
    if _value(inputs["Alpha"]) < 1.0:
        return "it is partly transparent (Alpha below 1)"
    if _value(inputs["Sheen Weight"]) > _CUTOFF:
        return "it has a sheen"
    if _value(inputs["Thin Film Thickness"]) > 0.0:
        return "it has a thin film"
    if "Thin Wall" in inputs and inputs["Thin Wall"].default_value and _value(inputs["Subsurface Weight"]) > _CUTOFF:
        return "its subsurface is thin-walled"
    return ""


def read(shader) -> Reading:
    """``shader`` (a Principled BSDF node) read: its values, or why Cycles must bake it."""
    why = _only_cycles(shader)
    if why:
        return Reading(cycles=why)
    values = {field: _value(shader.inputs[name]) for name, field in _VALUES.items()}
    bsdf = principled.Principled(**values, multiscatter=shader.distribution == "MULTI_GGX")
    generation = principled.CYCLES_5_3 if versions.principled_layers_per_channel() else principled.CYCLES_4_5
    return Reading(bsdf=bsdf, generation=generation)


def no_diffuse(bsdf: principled.Principled) -> str:
    """What takes all of the light above the diffuse base, in words ('' if something
    is left, or it is not known)."""
    said = [f"{name} {getattr(bsdf, field):g}" for name, field in (("Metallic", "metallic"),
                                                                  ("Transmission Weight", "transmission"))
            if getattr(bsdf, field) >= 1.0]
    return ", ".join(said) or "its coat and specular layers take all the light"
