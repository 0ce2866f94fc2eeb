"""The documentation stands on its own: the README stays a front page, and every docs link and
design citation in code and docs resolves to a file (and a section) inside the repository."""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
ARCHITECTURE = DOCS / "architecture.md"
SKIP_DIRS = {"out", "__pycache__", "node_modules"}  # and every hidden folder (.venv, .git, ...)
README_MAX_LINES = 300
OUTSIDE_CLIENT_MARKER = "<!-- outside-client -->"

# The section titles of docs/architecture.md: citations "docs/architecture.md section N" rely on
# them, so a renumbering or a renamed section fails here.
ARCHITECTURE_SECTIONS = (
    "1. Layout",
    "2. Frames, units, parameters",
    "3. The control loop (planner/)",
    "4. Patterns and shows (config/shows/*.toml)",
    "5. Tracking (tracker/) and the LED code",
    '6. Radio (radio/) — wire format "SSR1"',
    "7. Bus (swarmstage/) — eclipse-zenoh",
    "8. Monitoring — rerun",
    "9. Command line",
    '10. Quality measures (how "visually appealing" is judged)',
    "11. Config files (the formats tests write too)",
    "12. Dynamic patterns: animations and colour images (beyond the paper, as in Display Swarm)",
    "13. Obstacles, failed robots, robots that come and go",
    "14. The simulated camera, realistic by default",
    "15. Scale",
    "16. Lab cameras: real camera SDKs, camera clocks, exposure for LEDs",
    "17. Bus security: mutual TLS, roles, access control",
    "18. Campaigns: many randomized episodes, on one machine or a cluster",
)

DOCS_PATH = re.compile(r"(?<![\w./-])docs/[\w./-]*?\.md\b")
CITATION = re.compile(
    r"docs/architecture\.md\s+sections?\s+(\d+(?:\.\d+)?(?:(?:,\s*|\s+and\s+)\d+)*)"
)
# a citation of a design document that is not in the repository (the word in capitals followed by
# " section N", " N" or ".md"); spelt in two pieces so that this file does not match itself
FOREIGN_DESIGN = re.compile("DES" + r"IGN(?:\.md|\s+section|\s+\d)")
LINK = re.compile(r"(?<!!)\[[^\]\n]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^\s*(```|~~~)")


def repo_files(*suffixes: str) -> Iterator[Path]:
    for path in sorted(ROOT.rglob("*")):
        rel = path.relative_to(ROOT)
        if any(p.startswith(".") or p in SKIP_DIRS for p in rel.parts[:-1]):
            continue
        if path.is_file() and path.suffix in suffixes:
            yield path


def markdown_pages() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


def prose_lines(text: str) -> Iterator[tuple[int, str]]:
    """(line number, line) outside fenced code blocks, inline code spans removed."""
    fenced = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, re.sub(r"`[^`]*`", "", line)


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """Every heading anchor of a markdown page (a repeated heading gets -1, -2, ...)."""
    seen: dict[str, int] = {}
    out: set[str] = set()
    fenced = False
    for line in page.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if fenced or not m:
            continue
        base = slug(m.group(1))
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.add(base if k == 0 else f"{base}-{k}")
    return out


def architecture_sections() -> dict[int, str]:
    sections = {}
    for line in ARCHITECTURE.read_text(encoding="utf-8").splitlines():
        m = re.match(r"## (\d+)\. ", line)
        if m:
            sections[int(m.group(1))] = line[3:]
    return sections


def test_readme_is_a_front_page():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"
    text = "\n".join(lines)
    # the two set-up commands, exactly (.ci/run calls the second)
    assert "    bash scripts/sim.sh\n" in text
    assert "    bash scripts/test.sh\n" in text
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def test_architecture_keeps_the_section_numbers_and_titles():
    sections = architecture_sections()
    count = len(ARCHITECTURE_SECTIONS)
    assert [sections.get(n) for n in range(1, count + 1)] == list(ARCHITECTURE_SECTIONS)
    assert sorted(sections) == list(range(1, count + 1))


def test_every_docs_path_named_in_the_repository_exists():
    missing = []
    files = list(repo_files(".py", ".md", ".toml", ".sh", ".json5"))
    assert README in files and ARCHITECTURE in files
    for path in files:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for m in DOCS_PATH.finditer(line):
                if not (ROOT / m.group(0)).is_file():
                    missing.append(f"{path.relative_to(ROOT)}:{number}: {m.group(0)}")
    assert not missing, "docs paths that do not exist:\n" + "\n".join(missing)


def test_every_architecture_citation_names_a_section():
    sections = architecture_sections()
    bad = []
    cited = 0
    for path in repo_files(".py", ".md", ".toml", ".sh", ".json5"):
        text = path.read_text(encoding="utf-8")
        for m in CITATION.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            for number in re.findall(r"\d+(?:\.\d+)?", m.group(1)):
                cited += 1
                if int(number.split(".")[0]) not in sections:
                    bad.append(f"{path.relative_to(ROOT)}:{line}: section {number}")
    assert not bad, "citations of sections that do not exist:\n" + "\n".join(bad)
    assert cited >= 30  # the code cites the contract throughout


def test_no_citation_of_a_design_document_outside_the_repository():
    found = []
    for path in repo_files(".py", ".md", ".toml", ".sh", ".json5"):
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if FOREIGN_DESIGN.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not found, "cite docs/architecture.md section N instead:\n" + "\n".join(found)


@pytest.mark.parametrize("page", markdown_pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path):
    broken = []
    for number, line in prose_lines(page.read_text(encoding="utf-8")):
        for m in LINK.finditer(line):
            target = m.group(1)
            if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, ...
                continue
            file_part, _, anchor = target.partition("#")
            dest = page if not file_part else (page.parent / file_part).resolve()
            if not dest.exists():
                broken.append(f"{number}: {target}: no such file")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                broken.append(f"{number}: {target}: no heading with that anchor")
            elif ROOT not in dest.parents and dest != ROOT:
                broken.append(f"{number}: {target}: outside the repository")
    assert not broken, f"{page.relative_to(ROOT)}:\n" + "\n".join(broken)


def test_docs_pages_are_linked_from_the_readme():
    text = README.read_text(encoding="utf-8")
    linked = {m.group(1).partition("#")[0] for m in LINK.finditer(text)}
    unlinked = [p.name for p in sorted(DOCS.glob("*.md")) if f"docs/{p.name}" not in linked]
    assert not unlinked, f"docs pages the README does not link: {unlinked}"


def outside_client_example() -> str:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert lines.count(OUTSIDE_CLIENT_MARKER) == 1, "the outside-client marker line"
    i = lines.index(OUTSIDE_CLIENT_MARKER) + 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    assert i < len(lines) and lines[i].strip() == "```python", "a python block after the marker"
    end = lines.index("```", i + 1)
    return "\n".join(lines[i + 1 : end]) + "\n"


def test_outside_client_example_is_a_plain_zenoh_client():
    code = outside_client_example()
    tree = ast.parse(code)  # a syntax error fails here
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0])
    assert imported <= {"json", "struct", "numpy", "zenoh"}, imported
    # client mode, the default listening endpoint, the poses key and the SSPO header layout
    assert '"client"' in code
    assert "tcp/127.0.0.1:7447" in code
    assert "swarmstage/arena0/poses" in code
    assert '"<4sHIId"' in code and "22 + 19 * n" in code
    assert "print(" in code
