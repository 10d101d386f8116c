"""The user docs against the code: docs/scene-format.md names every field of
the one field table (engine/scene/fields.py), every section the code cites
in docs/scene-format.md or docs/how-it-works.md exists, and no file points
a reader to the team's internal notes, which are not part of the project."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from engine.scene.fields import FIELDS, keyable

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Where code, scenes and docs live (what a reader of the project sees).
SOURCES = ("engine", "anim", "tools", "scenes", "tests", "docs")
#: A citation: the doc's name, then the section's name in double quotes (it
#: may run over lines of a comment or docstring).
CITATION = re.compile(r'docs/(scene-format|how-it-works)\.md,?\s+"([^"]+)"')
#: The team's notes: named only here, as a pattern, so this file does not name them.
INTERNAL = re.compile(r"\b(SCENE_FORMAT|DESIGN|STYLE)\.md\b")


def _files():
    """The project's text files: those git tracks, else every file under SOURCES."""
    try:
        out = subprocess.run(["git", "ls-files", *SOURCES, "README.md", "pyproject.toml"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.split()
        paths = [ROOT / p for p in out]
    except (OSError, subprocess.CalledProcessError):
        paths = [p for s in SOURCES for p in (ROOT / s).rglob("*") if p.is_file()] + [ROOT / "README.md"]
    return [p for p in paths if p.suffix in (".py", ".md", ".toml") and p.is_file()]


def _headings(doc: str) -> list[str]:
    text = (DOCS / f"{doc}.md").read_text(encoding="utf-8")
    return [_words(line.lstrip("#")) for line in text.splitlines() if line.startswith("#")]


def _words(text: str) -> str:
    """Lower-case words of a citation or heading: comment markers and line
    breaks inside it removed, runs of spaces as one."""
    text = re.sub(r"\n\s*(#:?|//)?\s*", " ", text)
    return " ".join(text.replace("`", "").lower().split())


def citations():
    """(file, doc, section) of every section cited in the project's files."""
    out = []
    for path in _files():
        for m in CITATION.finditer(path.read_text(encoding="utf-8")):
            out.append((path.relative_to(ROOT).as_posix(), m.group(1), _words(m.group(2))))
    return out


def test_the_code_cites_sections_of_its_docs():
    found = citations()
    assert len(found) >= 10  # the pattern finds the code's citations at all
    assert ("engine/trace/shade.py", "scene-format", "reflection, fresnel and absorption") in found


@pytest.mark.parametrize("doc", ["scene-format", "how-it-works"])
def test_every_cited_section_exists(doc):
    headings = _headings(doc)
    missing = sorted({(f, s) for f, d, s in citations() if d == doc
                      and not any(h.startswith(s) or s in h for h in headings)})
    assert not missing, f"docs/{doc}.md has no section for: {missing}"


def test_no_file_names_the_team_notes():
    named = [f"{p.relative_to(ROOT)}:{n}" for p in _files()
             for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if INTERNAL.search(line)]
    assert not named


def test_scene_format_names_every_field():
    text = (DOCS / "scene-format.md").read_text(encoding="utf-8")
    def named(path):  # `path`, or its last name alone or as a table: `ior`, `[surface.material]`
        leaf = re.escape(path.rpartition(".")[2])
        return f"`{path}`" in text or re.search(rf"`\[{{0,2}}(\w+\.)*{leaf}\]{{0,2}}`", text)

    missing = [f"{table} {path}" for table, fields in FIELDS.items() for path in fields if not named(path)]
    assert not missing, f"docs/scene-format.md does not name: {missing}"


def test_scene_format_lists_every_keyable_material_field():
    text = (DOCS / "scene-format.md").read_text(encoding="utf-8")
    animation = text[text.index("## Animation"):]
    animation = animation[:animation.index("\n## ", 1)]
    missing = [p for p in keyable("surface") if p.startswith("material.") and f"`{p}`" not in animation]
    assert not missing, f'docs/scene-format.md "Animation" does not list as keyable: {missing}'
