"""tests/scripts/bundle_viewer.py's import resolution, by the rules of ES modules and
import maps (a relative specifier from its importer's folder, a bare name or prefix by
the map), and its refusals: a bare name the map does not hold, a path out of the page's
folder."""

import pytest

import bundle_viewer

MAP = {"three": "./node_modules/three/build/three.module.js", "three/addons/": "./node_modules/three/examples/jsm/"}


def test_relative_bare_and_prefixed_specifiers():
    assert bundle_viewer.resolve("./sh.js", "src/viewer.js", MAP) == "src/sh.js"
    assert bundle_viewer.resolve("../index.js", "src/a/b.js", MAP) == "src/index.js"
    assert bundle_viewer.resolve("three", "src/viewer.js", MAP) == "node_modules/three/build/three.module.js"
    assert (bundle_viewer.resolve("three/addons/loaders/GLTFLoader.js", "src/viewer.js", MAP)
            == "node_modules/three/examples/jsm/loaders/GLTFLoader.js")


@pytest.mark.parametrize("specifier, why", [("lodash", "does not name"), ("../../secret.js", "outside"),
                                            ("./../../x.js", "outside")])
def test_what_the_bundle_cannot_carry_is_refused(specifier, why):
    with pytest.raises(bundle_viewer.BundleError, match=why):
        bundle_viewer.resolve(specifier, "src/viewer.js", MAP)
