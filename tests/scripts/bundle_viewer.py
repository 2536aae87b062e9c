"""The browser viewer's run-time files, copied into ``viewer/site/`` for the extension
zip (``bpy.ops.prt.view`` serves that folder; docs/viewer.md).

    python tests/scripts/bundle_viewer.py [--output viewer/site]

What the page needs and nothing else, found rather than listed: index.html; every module
reached from its ``<script type="module">`` through static ``import``/``export ... from``
statements, recursively, bare names resolved by the page's own import map (three.js's
build, its core chunk, the addons and what they import); each ``new URL("...",
import.meta.url)`` the page's own sources fetch (relight.wasm, Draco's decoder folder);
the LICENSE of each npm package they come from (three.js's MIT notice travels with it).
The copy keeps the page's layout, ``node_modules/three/...`` included, so the import map
and viewer.js's Draco path hold unchanged and the files are byte for byte the checkout's.
The folder is generated and gitignored; it is replaced whole on every run.
"""

import argparse
import json
import pathlib
import posixpath
import re
import shutil
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
VIEWER = ROOT / "viewer"
SITE = VIEWER / "site"

# Files a loader fetches from a folder the page hands it (a URL ending in "/"), by name:
# DRACOLoader.setDecoderPath's wasm wrapper and decoder, and the JavaScript decoder it
# falls back to without WebAssembly.
FOLDER_FILES = {"node_modules/three/examples/jsm/libs/draco/": ("draco_wasm_wrapper.js", "draco_decoder.wasm",
                                                                 "draco_decoder.js")}

_IMPORT_MAP = re.compile(r'<script\s+type="importmap"\s*>(.*?)</script>', re.S)
_ENTRY = re.compile(r'<script\s+type="module"\s+src="([^"]+)"')
# Static imports start a line (JSDoc examples start " * import"); the clause between the
# keyword and ``from`` is names, braces, commas and ``*``/``as`` only.
_FROM = re.compile(r'^[ \t]*(?:import|export)\s+[\w\s{},*$]*?\bfrom\s*(["\'])([^"\']+)\1', re.M)
_BARE = re.compile(r'^[ \t]*import\s*(["\'])([^"\']+)\1', re.M)
_DYNAMIC = re.compile(r'\bimport\s*\(\s*["\']')
_FETCHED = re.compile(r'new URL\(\s*(["\'])([^"\']+)\1\s*,\s*import\.meta\.url\s*\)')


class BundleError(Exception):
    """The page names something the bundle cannot resolve; the message says what."""


def resolve(specifier: str, importer: str, imports: dict) -> str:
    """The page-relative path ``specifier`` names from the module at ``importer`` (a
    page-relative path), by the import map ``imports`` for bare names; never outside
    the page's folder (the bundle copies only from inside it)."""
    if specifier.startswith(("./", "../", "/")):
        found = posixpath.normpath(posixpath.join(posixpath.dirname(importer), specifier)).lstrip("/")
    elif specifier in imports:
        found = posixpath.normpath(imports[specifier].removeprefix("./"))
    else:
        prefixes = [(p, t) for p, t in imports.items() if p.endswith("/") and specifier.startswith(p)]
        if not prefixes:
            raise BundleError(f"{importer}: imports '{specifier}', which the import map of index.html does not name")
        prefix, target = prefixes[0]
        found = posixpath.normpath(target.removeprefix("./") + specifier[len(prefix):])
    if found == ".." or found.startswith("../"):
        raise BundleError(f"{importer}: '{specifier}' is outside the viewer's folder, which the bundle cannot carry")
    return found


def page_files(viewer: pathlib.Path = VIEWER) -> list[str]:
    """Every file (page-relative, sorted) the page at ``viewer/index.html`` loads."""
    html = (viewer / "index.html").read_text()
    found = _IMPORT_MAP.search(html)
    imports = json.loads(found.group(1))["imports"] if found else {}
    todo = [posixpath.normpath(src.removeprefix("./")) for src in _ENTRY.findall(html)]
    if not todo:
        raise BundleError(f"{viewer / 'index.html'}: no <script type=\"module\" src=...>, so nothing to bundle")
    seen = {"index.html"}
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        if not (viewer / path).is_file():
            raise BundleError(f"{path}: the page loads it but {viewer / path} is missing (run `make node`?)")
        if not path.endswith(".js"):
            continue
        text = (viewer / path).read_text()
        if _DYNAMIC.search(text):
            raise BundleError(f"{path}: a dynamic import(), which this bundler does not follow; make it static")
        todo += [resolve(m.group(2), path, imports) for rx in (_FROM, _BARE) for m in rx.finditer(text)]
        if path.startswith("node_modules/"):
            continue  # three's own default URLs (DRACOLoader's) are not what the page fetches
        for m in _FETCHED.finditer(text):
            target = resolve(m.group(2), path, imports)
            if m.group(2).endswith("/"):
                if target + "/" not in FOLDER_FILES:
                    raise BundleError(f"{path}: fetches from the folder '{m.group(2)}'; name the files it needs "
                                      "in FOLDER_FILES of tests/scripts/bundle_viewer.py")
                todo += [f"{target}/{name}" for name in FOLDER_FILES[target + "/"]]
            else:
                todo.append(target)
    packages = {"/".join(p.split("/")[:3 if p.split("/")[1].startswith("@") else 2])  # an @scope/name too
                for p in seen if p.startswith("node_modules/")}
    return sorted(seen | {f"{p}/LICENSE" for p in packages if (viewer / p / "LICENSE").is_file()})


def bundle(output: pathlib.Path = SITE, viewer: pathlib.Path = VIEWER) -> list[str]:
    """Copy the page's files into ``output`` (replaced whole); the files, page-relative."""
    files = page_files(viewer)
    part = output.with_name(output.name + ".part")
    shutil.rmtree(part, ignore_errors=True)
    for name in files:
        (part / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(viewer / name, part / name)
    shutil.rmtree(output, ignore_errors=True)
    part.replace(output)
    return files


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output", default=str(SITE), help="the folder to write (replaced whole)")
    args = parser.parse_args()
    out = pathlib.Path(args.output).resolve()
    try:
        files = bundle(out)
    except BundleError as err:
        raise SystemExit(f"bundle_viewer: {err}") from None
    size = sum((out / f).stat().st_size for f in files)
    print(f"bundled the viewer: {len(files)} files, {size:,} bytes in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
