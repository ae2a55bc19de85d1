"""No citation in the code points outside the repository.

The implementation specs the code used to cite ("spec 3.2", "spec section 4", "spec C5",
"spec qtr_attitude.md", "../shared/...") are not part of a clone; the code cites the docs/
pages instead (``docs/<plant>.md#<anchor>``, see docs/README.md) or the paper's own equation
numbers. This test scans every .py file under smc_gym/, agents/, train/ and eval/ for
out-of-repository citations and checks that every ``docs/<page>.md#<anchor>`` citation names
an existing page and a heading of that page (GitHub-style anchor).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("smc_gym", "agents", "train", "eval")

# Files other people were editing when the citations were rewritten; they still cite the old
# specs and are skipped until the rewrite is re-run on them, then this list is emptied.
PENDING_FILES: list[str] = []

# (what, pattern); each matched against the whole file text
OUTSIDE = [
    ("'spec <number>'", re.compile(r"\bspecs?\s+(?:sections?\s+)?\d", re.IGNORECASE)),
    ("'spec section'", re.compile(r"\bspecs?\s+sections?\b", re.IGNORECASE)),
    ("'spec <claim id>'", re.compile(r"\b[Ss]pecs?\s+[A-Z]\d")),
    ("a spec file ('spec <name>.md')", re.compile(r"\bspecs?\s+(?:``)?[\w-]+\.md\b", re.IGNORECASE)),
    ("a path out of the repository ('../shared')", re.compile(r"\.\./shared", re.IGNORECASE)),
    ("'shared/spec'", re.compile(r"shared/spec", re.IGNORECASE)),
]
DOCS_LINK = re.compile(r"\bdocs/([\w.-]+?)\.md(?:#([\w-]+))?")


def _slug(heading: str) -> str:
    """GitHub's heading anchor: lowercase, punctuation dropped (hyphens and spaces kept),
    spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    out, fence = set(), False
    for line in page.read_text(encoding="utf-8").splitlines():
        if line.lstrip().startswith("```"):
            fence = not fence
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m and not fence:
            out.add(_slug(m.group(1)))
    return out


ANCHORS = {p.stem: _anchors(p) for p in (ROOT / "docs").glob("*.md")}


def _files() -> list[str]:
    return sorted(str(p.relative_to(ROOT)) for d in SCANNED for p in (ROOT / d).rglob("*.py"))


def problems(rel: str) -> list[str]:
    """Every out-of-repository citation and every broken docs/ citation in one file."""
    return text_problems((ROOT / rel).read_text(encoding="utf-8"), rel)


def text_problems(text: str, rel: str = "<text>") -> list[str]:
    out = []

    def at(pos: int) -> str:
        return f"{rel}:{text.count(chr(10), 0, pos) + 1}"

    for what, rx in OUTSIDE:
        for m in rx.finditer(text):
            out.append(f"{at(m.start())}: {what}: {m.group(0)!r}")
    for m in DOCS_LINK.finditer(text):
        page, anchor = m.group(1), m.group(2)
        if page not in ANCHORS:
            out.append(f"{at(m.start())}: no page docs/{page}.md ({m.group(0)!r})")
        elif anchor and anchor not in ANCHORS[page]:
            out.append(f"{at(m.start())}: docs/{page}.md has no heading #{anchor}")
    return out


def test_docs_pages_have_headings():
    assert {"README", "cartpole", "qtr", "hover", "usv", "architecture"} <= set(ANCHORS)
    assert "metrics-and-logs" in ANCHORS["qtr"] and "spec-section-mapping" in ANCHORS["usv"]


@pytest.mark.parametrize("rel", _files())
def test_no_citation_outside_the_repository(rel):
    if rel in PENDING_FILES:
        pytest.skip(f"{rel}: pending, still being edited; re-run the citation rewrite on it and "
                    "remove it from PENDING_FILES")
    found = problems(rel)
    assert not found, "citations that point outside the repository or to a missing anchor:\n" + "\n".join(found)


def test_pending_files_are_still_pending():
    """An entry of PENDING_FILES that is clean (or gone) must be removed from the list, so
    that the scan above covers it again."""
    stale = [rel for rel in PENDING_FILES if not (ROOT / rel).exists() or not problems(rel)]
    assert not stale, f"no longer pending, remove from PENDING_FILES: {stale}"


def test_the_scan_catches_old_citations():
    """The patterns catch the citation forms the code used to have, and nothing else."""
    for old in ["(spec 3.2 [R])", "spec section 4 [C]", "(spec C4)", "spec qtr_attitude.md section 5",
                "spec ``cartpole.md``", "restored in spec\n3.3", "../shared/ANCHORS.md", "[spec 6, R]",
                "QTR, hover, USV specs 7", "Spec 7 U7", "docs/qtr.md#no-such-heading", "docs/nope.md#x"]:
        assert text_problems(f'"""{old}"""\n'), old
    ok = ('"""(docs/qtr.md#printed-form, reconstructed), C4 in docs/cartpole.md#claim-table; the env '
          'spec; CheckpointSpec; resolve_spec(env_id, sidecar); find_spec("numba"); docs/envs.md"""')
    assert text_problems(ok) == []
