"""The manual's generator (tests/scripts/gen_docs.py) refuses what would make a page lie or
leave a gap: an operator or property without a description, a problem Kind without a
troubleshooting entry, a glTF field without a meaning. Plain stubs stand in for the RNA."""

import pathlib
import types

import gen_docs


def _prop(identifier, description, kind="BOOLEAN", **more):
    fields = dict(identifier=identifier, name=identifier.title(), description=description, type=kind,
                  default=False, subtype="NONE", array_length=0)
    fields.update(more)
    return types.SimpleNamespace(**fields)


def _struct(identifier, description, props):
    rna_type = _prop("rna_type", "")  # every RNA struct has it; the reference skips it
    return types.SimpleNamespace(identifier=identifier, name=identifier, description=description,
                                 properties=[rna_type, *props])


def test_an_operator_or_property_without_a_description_is_named():
    described = _struct("PRT_OT_good", "Does a thing", [_prop("fine", "Says what it is")])
    silent_op = _struct("PRT_OT_silent", "", [_prop("count", "", kind="INT", default=3, hard_min=0, hard_max=8,
                                                    soft_min=0, soft_max=8)])
    group = _struct("PRT_SceneSettings", "Lighting", [_prop("strength", "Multiplies"), _prop("mystery", " ")])
    missing = gen_docs.missing_descriptions([("bpy.ops.prt.good", described), ("bpy.ops.prt.silent", silent_op)],
                                            [("Scene.prt", group)])
    assert missing == ["bpy.ops.prt.silent: the operator has no description",
                       "bpy.ops.prt.silent.count: no description",
                       "Scene.prt.mystery: no description"]
    assert gen_docs.missing_descriptions([("bpy.ops.prt.good", described)], []) == []


def test_a_kind_without_a_troubleshooting_entry_fails():
    trouble = {"STALE": ("the mesh changed", "re-bake"), "GONE": ("old", "old")}
    problems = gen_docs.trouble_problems(["STALE", "NEW_KIND"], trouble)
    assert any("Kind.NEW_KIND" in p for p in problems)
    assert any("TROUBLE['GONE']" in p for p in problems)
    assert gen_docs.trouble_problems(["STALE"], {"STALE": trouble["STALE"]}) == []


def test_every_kind_of_the_add_on_has_an_entry(tmp_path):
    kinds = gen_docs.kinds(gen_docs.ROOT / "operators" / "problems.py")
    assert kinds and all(comment for _, _, comment in kinds), "each Kind's comment is its cause"
    assert gen_docs.trouble_problems(name for name, _, _ in kinds) == []
    # and a Kind added to a copy of problems.py is caught
    source = (gen_docs.ROOT / "operators" / "problems.py").read_text()
    added = source.replace('    FAILED = "failed"', '    HAUNTED = "haunted"  # a new reason\n    FAILED = "failed"')
    copy = pathlib.Path(tmp_path) / "problems.py"
    copy.write_text(added)
    names = [name for name, _, _ in gen_docs.kinds(copy)]
    assert gen_docs.trouble_problems(names) == [
        "Kind.HAUNTED: no troubleshooting entry (TROUBLE in tests/scripts/gen_docs.py)"]


def test_every_gltf_field_has_a_meaning_and_a_new_one_fails():
    fields, texts = gen_docs.gltf_fields()
    assert {"format", "version", "light.local", "lights[].irradiance", "lamps[].kind", "texels.layout",
            "shapes.samples[].shape"} <= set(fields)
    assert gen_docs.field_problems(fields) == []
    assert gen_docs.field_problems([*fields, "brand_new"]) == [
        "extras.prt.brand_new: no meaning (FIELDS in tests/scripts/gen_docs.py)"]
    assert "changes" in texts and "version 3" in texts["changes"]


def test_the_operators_messages_are_found_with_their_files():
    messages = gen_docs.reports(gen_docs.ROOT / "operators")
    errors = [m for m in messages if m[2] == "ERROR"]
    assert errors and all(name.endswith(".py") and line > 0 for name, line, _, _ in errors)
    assert any("HDRI" in text for _, _, _, text in errors)
    # the packages' modules are read too, named by their path under operators/
    assert any(name == "data/baked.py" and level == "POLL" for name, _, level, _ in messages)
