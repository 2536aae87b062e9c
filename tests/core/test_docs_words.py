"""The manual speaks to its readers: no page of it (README.md, docs/*.md) and no module
docstring it is generated from (the core's API pages, the operators' and panels' modules)
names one of our issue numbers, which mean nothing to a user with no tracker."""

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
ISSUE = re.compile(r"\bissues?\s+#?\d+|(?<![\w&])#\d+\b", re.I)


def issue_numbers(text: str) -> list:
    return ISSUE.findall(text)


def _docstrings(path: pathlib.Path) -> str:
    tree = ast.parse(path.read_text())
    nodes = [tree] + [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))]
    return "\n".join(d for n in nodes if (d := ast.get_docstring(n)))


def test_the_rule_finds_an_issue_number():
    assert issue_numbers("# Texel bakes (issue 18)") == ["issue 18"]
    assert issue_numbers("what issues 19 and 20 added; see (#21)") == ["issues 19", "#21"]
    assert issue_numbers("a page wrapped before the (issue\n18) number") == ["issue\n18"]
    assert issue_numbers("the bake's issues are its own") == []


def test_no_page_of_the_manual_names_an_issue_number():
    pages = [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))
    found = {str(p.relative_to(ROOT)): hits for p in pages if (hits := issue_numbers(p.read_text()))}
    assert found == {}


def test_no_docstring_of_the_code_names_an_issue_number():
    modules = [p for layer in ("prt", "operators", "panels") for p in sorted((ROOT / layer).rglob("*.py"))]
    found = {str(p.relative_to(ROOT)): hits for p in modules if (hits := issue_numbers(_docstrings(p)))}
    assert found == {}
