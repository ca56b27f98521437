"""The documentation a user reads: links that point somewhere, nothing that cites what a user
cannot look up, and a README a newcomer reads in one sitting."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md"),
                ROOT / "benchmarks" / "README.md"])
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
# What a user of the repository cannot look up: the project's private specification, its issue
# tracker, or files outside the repository.
CITATION = re.compile(
    r"SPEC ?§|SPEC [0-9]|\bissue [0-9]+|\bissues? #[0-9]+|notes/sensors\.md|\.\./shared")


def _anchor(title: str) -> str:
    """GitHub's heading anchor: lower case, punctuation dropped, spaces to hyphens."""
    t = re.sub(r"[^\w\- ]", "", title.strip().lower())
    return t.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    out: set[str] = set()
    fence = False
    for line in page.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and line.startswith("#"):
            out.add(_anchor(line.lstrip("#")))
    return out


def _links(page: Path) -> list[str]:
    text = re.sub(r"(?ms)^```.*?^```", "", page.read_text(encoding="utf-8"))
    text = re.sub(r"`[^`\n]*`", "", text)
    return [a or b for a, b in LINK.findall(text)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_at_a_file_and_heading(page: Path) -> None:
    broken = []
    for target in _links(page):
        if re.match(r"^[a-z]+://", target) or target.startswith("mailto:"):
            continue
        path, _, frag = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            broken.append(f"{target} (no such file)")
        elif frag and dest.suffix == ".md" and frag not in _anchors(dest):
            broken.append(f"{target} (no heading #{frag})")
    assert not broken, f"{page.relative_to(ROOT)}: broken links: {broken}"


def _tracked(*paths: str) -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", *paths], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out]


def test_user_facing_text_cites_nothing_a_user_cannot_look_up() -> None:
    files = [p for p in _tracked("README.md", "docs", "src", "ros2")
             if p.suffix in {".md", ".py", ".yaml", ".yml", ".xml", ".cfg", ".json"}]
    assert files
    hits = []
    for p in files:
        for n, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if CITATION.search(line):
                hits.append(f"{p.relative_to(ROOT)}:{n}: {line.strip()[:90]}")
    assert not hits, ("cites a private spec, an issue or a file outside the repo:\n"
                      + "\n".join(hits[:40]))


def test_readme_starts_with_the_two_set_up_commands_and_stays_short() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert lines[0] == "```bash"
    assert "sentinel experiment" in lines[1]
    assert "pip install -e ." in lines[1]
    assert "pytest" in lines[2]
    assert "[test]" in lines[2]
    assert lines[3] == "```"
    assert len(lines) < 200
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert lines[2] in ci, ".ci/run must run the README's test command"
