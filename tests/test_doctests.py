"""The examples of the documentation run and say what they show.

- every thbcad module whose source holds ``>>>`` has its docstring examples run by :mod:`doctest` (found by
  scanning the files, imported only inside the test); an example that makes a build123d face is skipped only
  when build123d is not installed;
- the README's Python blocks are run, and what their comments claim is checked (``expr  # literal`` compares
  ``expr`` with the literal; other claims are checked one by one below).
"""

from __future__ import annotations

import ast
import doctest
import importlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = ROOT / "thbcad"
README = ROOT / "README.md"
HAS_BUILD123D = importlib.util.find_spec("build123d") is not None

# doctests of these modules take seconds (mark them slow): none today (thbcad.api's parameterize example ~1 s)
SLOW_DOCTESTS: set[str] = set()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def doctest_modules() -> list[str]:
    """thbcad modules with a ``>>>`` in their source (no import at collection)."""
    return sorted(
        _module_name(p)
        for p in PACKAGE_DIR.rglob("*.py")
        if "__pycache__" not in p.parts and ">>>" in p.read_text(encoding="utf-8")
    )


def _needs_build123d(test: doctest.DocTest) -> bool:
    return any("build123d" in ex.source or re.search(r"\bface\(", ex.source) for ex in test.examples)


def test_doctest_modules_found():
    modules = doctest_modules()
    # the modules documented with examples when this test was written; more are welcome
    for name in ("thbcad.splines.thb", "thbcad.api", "thbcad.iga", "thbcad.geometry.square"):
        assert name in modules, f"{name} has no >>> example any more"


@pytest.mark.parametrize(
    "module_name",
    [pytest.param(m, marks=pytest.mark.slow) if m in SLOW_DOCTESTS else m for m in doctest_modules()],
)
def test_docstring_examples(module_name):
    module = importlib.import_module(module_name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    tests = [t for t in finder.find(module, module_name) if t.examples]
    # a ">>>" in the source that doctest does not see (e.g. in a comment or a non-docstring string) is no example
    assert tests, f"{module_name} has '>>>' in its source but no doctest is found in its docstrings"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    skipped, report = [], []
    for test in tests:
        if not HAS_BUILD123D and _needs_build123d(test):
            skipped.append(test.name)
            continue
        runner.run(test, out=report.append)
    results = runner.summarize(verbose=False)
    assert results.failed == 0, f"{results.failed} failing example(s) in {module_name}:\n" + "".join(report)
    if skipped and results.attempted == 0:
        pytest.skip(f"build123d is not installed: {', '.join(skipped)}")


# ------------------------------------------------------------------------------------------------ the README


def readme_python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), flags=re.S | re.M)


def _literal_claims(block: str) -> list[tuple[str, object, int]]:
    """(expression, claimed value, line) for the lines ``expression  # python literal``."""
    claims = []
    for number, line in enumerate(block.splitlines(), 1):
        code, sep, comment = line.partition("#")
        if not sep or "=" in code.replace("==", ""):
            continue
        try:
            ast.parse(code.strip(), mode="eval")
            value = ast.literal_eval(comment.strip())
        except (SyntaxError, ValueError):
            continue
        claims.append((code.strip(), value, number))
    return claims


def test_readme_blocks_are_all_tested():
    blocks = readme_python_blocks()
    assert len(blocks) == 3, (
        f"README.md has {len(blocks)} python blocks; tests/test_doctests.py checks 3 (the THBSpace example, "
        f"the plate with holes and the pytest plugin example): add a test for the new one"
    )


@pytest.mark.slow  # 5-20 s
def test_readme_plate_with_holes_example(tmp_path, monkeypatch, capsys):
    block = next(b for b in readme_python_blocks() if "shapely.box" in b)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert capsys.readouterr().out.strip() == "True True"
    r = namespace["r"]
    assert r.layout.region.num_holes == 2 and len(r.patches) > 4
    assert all((tmp_path / name).stat().st_size > 0 for name in ("plate.vtu", "plate.step", "plate.xml"))


def test_readme_thb_space_example():
    block = next(b for b in readme_python_blocks() if "THBSpace(" in b)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    claims = _literal_claims(block)
    assert [c[0] for c in claims] == ["space.num_functions, space.functions_per_level"], claims
    for expression, value, line in claims:
        got = eval(expression, namespace)
        assert got == value, f"README.md block line {line}: {expression} is {got!r}, the README says {value!r}"
    assert tuple(got) == (55, [47, 8])
    # B = space.evaluate(...)   # scipy.sparse CSR, points x functions
    import scipy.sparse

    B, space = namespace["B"], namespace["space"]
    assert scipy.sparse.issparse(B) and B.format == "csr"
    assert B.shape == (2, space.num_functions)
    # the values of a THB basis at a point sum to one (and are not all zero: the example evaluates something)
    assert abs(B.sum(axis=1) - 1).max() < 1e-12


def test_readme_pytest_plugin_example(tmp_path):
    """The README's example tests, run by pytest with the installed plugin: one test per catalog domain plus
    the factory test, all passing."""
    from thbcad import domains

    block = next(b for b in readme_python_blocks() if "thbcad_domain" in b)
    (tmp_path / "test_readme_example.py").write_text(block)
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rN", "test_readme_example.py"],
        cwd=tmp_path, capture_output=True, text=True,
    )
    expected = len(domains.list_domains()) + 1
    assert run.returncode == 0, run.stdout + run.stderr
    assert re.search(rf"\b{expected} passed\b", run.stdout), (expected, run.stdout)
