"""Every link to the method page resolves, and nothing cites a method file outside the repository.

The method is documented in ``docs/method.md``; code, tests and pages cite it by
relative links such as ``../docs/method.md#4-reference-results`` (from ``tests/``).
A link resolves when the path, taken relative to the citing file, names an
existing file and the anchor is the slug of one of its headings (levels 1-3,
the levels the documentation site gives anchors: ``myst_heading_anchors`` in
``docs/conf.py``). The slug is the one GitHub and MyST compute: lower case,
punctuation removed except ``-`` and ``_``, spaces replaced by ``-``, and
``-1``, ``-2``, ... appended to repeated headings.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: Where citations are looked for: folders (searched recursively) and single files.
FOLDERS = ("src", "tests", "examples", "benchmarks", "docs", "tools", ".ci")
FILES = ("README.md", "CONTRIBUTING.md", "CHANGELOG.md", "BENCHMARKS.md", "Makefile",
         "pyproject.toml")
SUFFIXES = {".py", ".md", ".rst", ".txt", ".toml", ".cfg", ".html", ""}
SKIP_PARTS = {"_build", "__pycache__", ".venv", "generated", "gallery_build", "_data"}

#: Scripts that write a page: the links in their text are relative to the page they write.
GENERATED = {
    "examples/validation.py": "docs/validation.md",
    "examples/validation_loops.py": "docs/validation_loops.md",
    "tests/test_bad_input.py": "docs/errors.md",
    "benchmarks/report.py": "BENCHMARKS.md",
}

# built from parts so that this file does not cite anything itself
_NAME = "method" + r"\.md"
LINK = re.compile(r"(?P<path>[\w./-]*(?<![\w-])" + _NAME + r")#(?P<anchor>[\w-]*)")
LOCAL = re.compile(r"\]\(#(?P<anchor>[\w-]+)\)")
OUTSIDE = re.compile(r"(?P<path>[\w./-]*)" + "METHOD" + r"\.md")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^\s*(```|~~~)")


def slug(heading: str) -> str:
    """GitHub's and MyST's anchor of a Markdown heading (without the duplicate suffix)."""
    text = heading.strip()
    text = re.sub(r"`([^`]*)`", r"\1", text)                # code spans keep their text
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)  # links keep their text
    text = re.sub(r"<[^>]+>", "", text)                     # inline HTML goes
    text = text.lower().replace(" ", "-")
    return re.sub(r"[^\w\- ]", "", text)


def anchors(page: Path, max_level: int = 3) -> set[str]:
    """The anchors of a Markdown page: slugs of its headings up to ``max_level``."""
    out: set[str] = set()
    seen: dict[str, int] = {}
    fenced = False
    for line in page.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        m = None if fenced else HEADING.match(line)
        if m is None or len(m.group(1)) > max_level:
            continue
        base = slug(m.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def _files() -> list[Path]:
    found = [ROOT / name for name in FILES if (ROOT / name).is_file()]
    for folder in FOLDERS:
        for p in sorted((ROOT / folder).rglob("*")):
            rel = p.relative_to(ROOT)
            # an editable install's metadata (src/*.egg-info/PKG-INFO holds a copy of the
            # README, whose links are relative to the repository root) is not a source
            if (p.is_file() and p.suffix in SUFFIXES and not SKIP_PARTS & set(rel.parts)
                    and not any(part.endswith(".egg-info") for part in rel.parts)):
                found.append(p)
    return found


def _base(path: Path) -> Path:
    """The folder that the links in ``path`` are relative to."""
    rel = path.relative_to(ROOT).as_posix()
    return (ROOT / GENERATED[rel]).parent if rel in GENERATED else path.parent


def _area(path: Path) -> str:
    parts = path.relative_to(ROOT).parts
    return parts[0] if len(parts) > 1 else "top level"


def _citations(area: str) -> list[tuple[Path, int, re.Match[str]]]:
    out = []
    for path in _files():
        if _area(path) != area:
            continue
        for k, line in enumerate(path.read_text(encoding="utf-8", errors="replace")
                                 .splitlines(), start=1):
            out.extend((path, k, m) for m in LINK.finditer(line))
    return out


AREAS = [*FOLDERS, "top level"]

def test_method_page_has_the_fixed_sections() -> None:
    have = anchors(ROOT / "docs" / "method.md")
    expected = ["1-why-decouple", "2-the-model", "3-preprocessing", "4-reference-results",
                "5-cpd-algorithms", "6-interaction-measures", "7-classical-decouplers",
                "8-loops-and-stability"]
    missing = [a for a in expected if a not in have]
    assert not missing, f"docs/method.md lacks the sections {missing}"


@pytest.mark.parametrize("area", AREAS)
def test_every_method_link_resolves(area: str) -> None:
    bad = []
    for path, k, m in _citations(area):
        where = f"{path.relative_to(ROOT)}:{k}"
        target = (_base(path) / m.group("path")).resolve()
        if not target.is_file():
            bad.append(f"{where}: {m.group(0)!r}: no file {target}")
        elif not m.group("anchor"):
            bad.append(f"{where}: {m.group(0)!r}: cite a section (an anchor after '#')")
        elif m.group("anchor") not in anchors(target):
            bad.append(f"{where}: {m.group(0)!r}: no heading with that anchor in {target.name}")
    assert not bad, "\n".join(bad)


def test_method_page_local_links_resolve() -> None:
    page = ROOT / "docs" / "method.md"
    have = anchors(page)
    bad = [m.group("anchor") for m in LOCAL.finditer(page.read_text(encoding="utf-8"))
           if m.group("anchor") not in have]
    assert not bad, f"docs/method.md links to missing anchors {bad}"


@pytest.mark.parametrize("area", AREAS)
def test_no_method_citation_points_outside_the_repository(area: str) -> None:
    bad = []
    for path in _files():
        if _area(path) != area:
            continue
        for k, line in enumerate(path.read_text(encoding="utf-8", errors="replace")
                                 .splitlines(), start=1):
            for m in OUTSIDE.finditer(line):
                target = (_base(path) / (m.group(0))).resolve()
                if not (target.is_file() and target.is_relative_to(ROOT)):
                    bad.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()}")
    assert not bad, "cite docs/method.md by a relative link instead:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    ("heading", "expected"),
    [
        ("1. Why decouple", "1-why-decouple"),
        ("10. Many sets", "10-many-sets"),
        ("Real factors from complex data", "real-factors-from-complex-data"),
        ("The candidate search (`robust_decouple`)", "the-candidate-search-robust_decouple"),
        ("Loops: [stability](x.md) & *margins*", "loops-stability--margins"),
        ("  Trailing space  ", "trailing-space"),
    ],
)
def test_slug(heading: str, expected: str) -> None:
    assert slug(heading) == expected


def test_slug_matches_myst() -> None:
    # the documentation site's anchors come from MyST (myst-parser, the `docs` extra)
    myst = pytest.importorskip("myst_parser.mdit_to_docutils.base")
    for heading in ["1. Why decouple", "Weights per entry", "A (b) c: d-e_f", "x  y"]:
        assert slug(heading) == myst.default_slugify(heading)


def test_anchors_number_repeats_and_skip_code(tmp_path: Path) -> None:
    page = tmp_path / "p.md"
    page.write_text("# A\n## Notes\n```\n# not a heading\n```\n### Notes\n#### Deep\n",
                    encoding="utf-8")
    assert anchors(page) == {"a", "notes", "notes-1"}


def test_the_checks_catch_bad_links(tmp_path: Path) -> None:
    # the patterns find what they must (a test that cannot fail is worthless)
    line = "see [m](../docs/meth" + "od.md#9-nowhere) and METH" + "OD.md section 2"
    m = LINK.search(line)
    assert m is not None and m.group("path") == "../docs/method.md"
    assert m.group("anchor") == "9-nowhere"
    assert "9-nowhere" not in anchors(ROOT / "docs" / "method.md")
    o = OUTSIDE.search(line)
    assert o is not None and not (tmp_path / o.group(0)).exists()
