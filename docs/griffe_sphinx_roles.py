"""Griffe extension of the docs build: Sphinx roles in thbcad's docstrings become cross-references.

thbcad's docstrings are Google style (``Args:``, ``Returns:``) but name other objects with Sphinx roles
(``:class:`thbcad.THBSpline```, ``:func:`~thbcad.cad.face_boundary```). Markdown does not know them, so they would
show as ":class:" followed by code. This extension rewrites each role, before mkdocstrings renders the docstring,
into an *optional* mkdocs-autorefs reference: a link where the target is documented, plain code where it is not
(an optional reference never warns, so the strict build stays strict about everything else).

Names are resolved like Sphinx does it, roughly: ``~a.b.C`` shows ``C``; a name is looked up from the docstring's
object outwards (its class, its module, the packages above), then as written; the lazily imported public names of ``thbcad/__init__.py``
(``thbcad.THBSpline``, ``thbcad.Boundary``, ...) point to the modules that define them.
"""

from __future__ import annotations

import ast
import html
import re
from pathlib import Path

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`(?P<target>[^`]+)`")
PACKAGE = Path(__file__).resolve().parents[1] / "thbcad"


def lazy_names(package: Path = PACKAGE) -> dict[str, str]:
    """``thbcad.NAME`` (``thbcad.cad.NAME``, ...) -> the object's full path, from the ``_LAZY`` tables of the
    packages' ``__init__.py`` (names imported on first use, which a static analysis does not see)."""
    out = {}
    for init in sorted(package.rglob("__init__.py")):
        dotted = ".".join(init.parent.relative_to(package.parent).parts)
        for node in ast.walk(ast.parse(init.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_LAZY" for t in node.targets):
                for name, mod in ast.literal_eval(node.value).items():
                    out[f"{dotted}.{name}"] = mod if mod.endswith("." + name) else f"{mod}.{name}"
    return out


class SphinxRoles(griffe.Extension):
    """Rewrite ``:role:`target``` in every docstring into an optional autorefs cross-reference."""

    def __init__(self) -> None:
        super().__init__()
        self.lazy = lazy_names()

    def identifier(self, target: str, obj: griffe.Object, loader) -> str:
        """The documented object ``target`` names, seen from ``obj``'s docstring (the first candidate that exists)."""
        candidates = []
        scope = obj
        while scope is not None:  # the object itself, its class, its module, the packages above it
            candidates.append(f"{scope.path}.{target}")
            scope = scope.parent
        candidates.append(target)
        resolved = []
        for name in candidates:
            for short, full in self.lazy.items():
                if name == short or name.startswith(short + "."):
                    resolved.append(full + name[len(short):])
            resolved.append(name)
        for ident in resolved:
            try:
                loader.modules_collection[ident]
            except Exception:  # noqa: BLE001 - griffe raises KeyError or an alias resolution error
                continue
            return ident
        return target

    def rewrite(self, text: str, obj: griffe.Object, loader) -> str:
        def one(match: re.Match) -> str:
            target = match["target"].strip()
            shown = target.lstrip("~")
            if target.startswith("~"):
                shown = shown.rsplit(".", 1)[-1]
            ident = self.identifier(target.lstrip("~").rstrip("()").lstrip("."), obj, loader)
            return f'<autoref identifier="{html.escape(ident)}" optional><code>{html.escape(shown)}</code></autoref>'

        return ROLE.sub(one, text)

    def on_object(self, *, obj: griffe.Object, loader, **kwargs) -> None:
        if obj.is_alias or obj.docstring is None:
            return
        obj.docstring.value = self.rewrite(obj.docstring.value, obj, loader)
