"""The documentation site (docs/, mkdocs.yml) stays true and small: the command-line output it quotes is what the
command line prints, its pictures exist and are small, and the docs build's griffe extension turns Sphinx roles
into cross-references. (The build itself, ``mkdocs build --strict``, runs in .ci/run after the tests.)"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "80"}  # argparse wraps the help at the terminal's width
    return subprocess.run([sys.executable, "-m", "thbcad", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=120)


def quoted_blocks(page: Path) -> list[str]:
    """The ```text blocks of a page."""
    return re.findall(r"```text\n(.*?)```", page.read_text(encoding="utf-8"), flags=re.DOTALL)


def test_help_quoted_in_getting_started_is_the_real_one():
    block = next(b for b in quoted_blocks(DOCS / "getting-started.md") if b.startswith("$ thbcad --help"))
    quoted = block.split("\n", 1)[1]
    assert run_cli("--help").stdout == quoted


def test_exit_2_messages_quoted_in_the_report_page(tmp_path):
    block = next(b for b in quoted_blocks(DOCS / "guide" / "report.md") if "nosuch.csv" in b)
    (tmp_path / "outline.csv").write_text("0,0\n1,0\n1,1\n0,1\n")
    lines = block.strip().splitlines()
    pairs = [(lines[i], lines[i + 1]) for i in range(0, len(lines), 2)]
    assert len(pairs) == 3
    for command, message in pairs:
        args = command.removeprefix("$ thbcad ").split()
        done = run_cli(*args, cwd=tmp_path)
        assert done.returncode == 2, command
        assert done.stderr.strip() == message, command
        assert not any(p.name.startswith("x.") for p in tmp_path.iterdir())


def test_pictures_exist_and_are_small():
    pages = sorted(DOCS.rglob("*.md"))
    linked = [(page, link) for page in pages
              for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text(encoding="utf-8"))]
    assert linked, "the gallery shows pictures"
    for page, link in linked:
        assert (page.parent / link).is_file(), (page, link)
    for png in DOCS.rglob("*.png"):
        assert png.stat().st_size < 150_000, f"{png}: keep the committed pictures small (make_figures.py)"


def test_sphinx_roles_become_optional_cross_references():
    griffe = pytest.importorskip("griffe", reason="the docs extra (pip install -e '.[docs]') brings griffe")
    sys.path.insert(0, str(DOCS))
    try:
        import griffe_sphinx_roles as roles
    finally:
        sys.path.remove(str(DOCS))
    assert roles.lazy_names()["thbcad.THBSpline"] == "thbcad.splines.thb.THBSpline"
    assert roles.lazy_names()["thbcad.cad.face_boundary"] == "thbcad.cad.faces.face_boundary"
    ext = roles.SphinxRoles()
    loader = griffe.GriffeLoader(search_paths=[str(ROOT)])
    loader.load("thbcad")
    loader.resolve_aliases(external=False)
    api = loader.modules_collection["thbcad.api"]
    text = ext.rewrite("see :class:`thbcad.THBSpline` and :func:`~thbcad.cad.face_boundary` and :class:`Result`",
                       api, loader)
    assert '<autoref identifier="thbcad.splines.thb.THBSpline" optional><code>thbcad.THBSpline</code>' in text
    assert '<autoref identifier="thbcad.cad.faces.face_boundary" optional><code>face_boundary</code>' in text
    assert '<autoref identifier="thbcad.api.Result" optional><code>Result</code>' in text
    assert ":class:" not in text and ":func:" not in text
