"""No page states a figure without the command that produced it (issue 21): every section
of README.md and docs/*.md that states a measured figure (a percentage, a time, a
speed-up, a size) names a command in the same section: a `make` target, a script or
test under tests/, a pytest, gltf-transform or node run. Figures inside a quoted report
(*"..."*: the operator's own words, shown as an example) are not claims; the sections
listed in ``NO_MEASUREMENTS`` state thresholds, constants and definitions only."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
FIGURE = re.compile(r"(?<![\w.])\d[\d,]*(?:\.\d+)?\s?(?:%|ms\b|s\b|x\b|MiB\b|KiB\b|kB\b|MB\b|bytes\b|µs\b)")
COMMAND = re.compile(r"`(?:make [\w.-]+|python3? [^`]+|(?:\.venv/bin/)?pytest[^`]*|PRT_ZIP=[^`]*|"
                     r"tests/[\w/.-]+\.(?:py|mjs)[^`]*|bash [^`]+|node [^`]+|npm [^`]+|gltf-transform[^`]*|"
                     r"tests/gltf/node_modules[^`]*)`|\]\((?:\.\./)?tests/")
QUOTED = re.compile(r'\*"[^"]*"\*', re.S)
CODE = re.compile(r"```.*?```|`[^`]*`", re.S)
# (page, section heading): why its figures are no measurement.
NO_MEASUREMENTS = {
    ("docs/api.md", "The Python core (`prt/`, numpy only, no bpy)"): "a threshold (0.1 % of the light)",
    ("docs/conventions.md", "6. Storage layout (`operators/data/mesh_io.py`, `operators/properties.py`, "
                            "`prt/gltf.py`, `operators/ops/export_operator.py`)"):
        "constants of the format (683 lm/W, a 12-byte hash)",
    ("docs/glossary.md", "Glossary"): "definitions (what p95 and 1 % mean)",
    ("docs/shape_keys.md", "What a bake holds"): "the bake's thresholds (5 % of the sky)",
}


def pages() -> list:
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))


def sections(text: str) -> list:
    """(heading, body) of each section, the text before the first heading as '(top)'."""
    bodies = re.split(r"^#{1,6} .*$", text, flags=re.M)
    return list(zip(["(top)"] + re.findall(r"^#{1,6} (.*)$", text, flags=re.M), bodies, strict=True))


def unsourced(text: str) -> list:
    """(heading, figures) of each section stating figures without a command."""
    found = []
    for heading, body in sections(text):
        claims = CODE.sub(" ", QUOTED.sub(" ", body))
        figures = FIGURE.findall(claims)
        if figures and not COMMAND.search(body):
            found.append((heading, figures))
    return found


def test_every_section_stating_a_figure_names_its_command():
    missing = []
    for page in pages():
        name = page.relative_to(ROOT).as_posix()
        missing += [(name, heading, figures[:3]) for heading, figures in unsourced(page.read_text())
                    if (name, heading) not in NO_MEASUREMENTS]
    assert not missing, "figures without the command that produced them: " + "; ".join(map(str, missing))


def test_the_exempt_sections_still_exist_and_state_figures():
    """An exemption whose section is gone, or no longer states a figure, is stale."""
    for (name, heading), why in NO_MEASUREMENTS.items():
        text = (ROOT / name).read_text()
        assert any(h == heading and FIGURE.search(CODE.sub(" ", b)) for h, b in sections(text)), (name, heading, why)


def test_the_rule_finds_a_figure_without_its_command_and_takes_one_with_it():
    assert unsourced("## Speed\nA turn takes 1.2 ms at 100k vertices.\n") == [("Speed", ["1.2 ms"])]
    assert unsourced("## Speed\nA turn takes 1.2 ms (`python tests/bench/relight_bench.py`).\n") == []
    assert unsourced('## Report\nIt says *"baked in 0.4 s"*.\n') == []
