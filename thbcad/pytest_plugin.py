"""pytest plugin of thbcad (registered through the ``pytest11`` entry point): the sample domains as fixtures.

A project that installs thbcad gets, in every test module:

* ``thbcad_domain``: a :class:`thbcad.Boundary` of each catalog domain (:mod:`thbcad.domains`), the test being
  parametrised over the catalog with the domain names as ids (``test_x[jigsaw_piece]``);
* ``thbcad_face``: the same domains as build123d ``Face`` objects in the XY plane (skipped, with the reason, when
  build123d is not importable);
* ``thbcad_domain_name`` and ``thbcad_domain_spec``: the name and the catalog entry (difficulty, expected
  method) of the current parameter; ``thbcad_domain``, ``thbcad_face`` and these share one parameter, so a test
  that asks for several of them gets matching values;
* ``thbcad_domain_factory``: ``thbcad_domain_factory("jigsaw_piece", depth=0.1, n=200)`` builds a Boundary
  with custom sizes, ``thbcad_domain_factory.face(name, plane=None, **sizes)`` a Face.

The marker ``@pytest.mark.thbcad_domains("hexagon", "c_channel")`` (or ``difficulty="easy"``,
``method="linear"``) restricts the parametrization of a test.

This module is imported by every pytest run in an environment where thbcad is installed, so it imports only
pytest at import time; :mod:`thbcad.domains` (numpy) is imported when a test asks for a domain fixture and
build123d only when a test asks for a face.
"""

from __future__ import annotations

import functools
from typing import Any

import pytest

_PARAM = "thbcad_domain_name"
_MARKER = "thbcad_domains"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        f"{_MARKER}(*names, difficulty=None, method=None): run the thbcad_domain / thbcad_face fixtures only on "
        "these catalog domains (names, a difficulty easy/medium/hard, an expected method linear/nonlinear/indirect)",
    )


def _selected_names(metafunc: pytest.Metafunc) -> list[str]:
    from thbcad import domains

    marker = metafunc.definition.get_closest_marker(_MARKER)
    if marker is None:
        return list(domains.CATALOG)
    wanted = {str(a) for a in marker.args}
    unknown = sorted(wanted - set(domains.CATALOG))
    if unknown:
        raise pytest.UsageError(
            f"{metafunc.definition.nodeid}: @pytest.mark.{_MARKER} names unknown domain(s) {unknown}; "
            f"known: {', '.join(domains.CATALOG)}"
        )
    specs = domains.list_domains(marker.kwargs.get("difficulty"), marker.kwargs.get("method"))
    names = [s.name for s in specs if not wanted or s.name in wanted]
    if not names:
        raise pytest.UsageError(f"{metafunc.definition.nodeid}: @pytest.mark.{_MARKER}{marker.args} selects no domain")
    return names


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Parametrise every test that (directly or through other fixtures) uses a thbcad domain fixture."""
    if _PARAM not in metafunc.fixturenames:
        return
    for mark in metafunc.definition.iter_markers("parametrize"):
        argnames = mark.args[0] if mark.args else mark.kwargs.get("argnames", "")
        if isinstance(argnames, str):
            argnames = [a.strip() for a in argnames.split(",")]
        if _PARAM in argnames:  # the test chose its domains itself
            return
    names = _selected_names(metafunc)
    metafunc.parametrize(_PARAM, names, ids=names, indirect=True)


@functools.lru_cache(maxsize=None)
def _default_boundary(name: str) -> Any:
    from thbcad import domains

    return domains.boundary(name)


@functools.lru_cache(maxsize=None)
def _default_face(name: str) -> Any:
    from thbcad import domains

    return domains.face(name)


def _require_build123d(what: str) -> None:
    try:
        import build123d  # noqa: F401
    except ImportError as exc:
        pytest.skip(f"{what} needs build123d, which is not importable here ({exc}); pip install build123d")


@pytest.fixture
def thbcad_domain_name(request: pytest.FixtureRequest) -> str:
    """Name of the current catalog domain (the parameter shared by the thbcad domain fixtures)."""
    name = getattr(request, "param", None)
    if name is None:
        raise pytest.UsageError(
            "thbcad_domain_name has no parameter: request thbcad_domain / thbcad_face / thbcad_domain_name as a "
            "test argument (not through request.getfixturevalue), or use thbcad_domain_factory"
        )
    return name


@pytest.fixture
def thbcad_domain_spec(thbcad_domain_name: str) -> Any:
    """The :class:`thbcad.domains.DomainSpec` of the current domain (difficulty, expected method, defaults)."""
    from thbcad import domains

    return domains.get(thbcad_domain_name)


@pytest.fixture
def thbcad_domain(thbcad_domain_name: str) -> Any:
    """A :class:`thbcad.Boundary` of each catalog domain at its default sizes (ids: the domain names)."""
    return _default_boundary(thbcad_domain_name)


@pytest.fixture
def thbcad_face(thbcad_domain_name: str) -> Any:
    """A build123d ``Face`` (XY plane) of each catalog domain at its default sizes; skipped without build123d."""
    _require_build123d("thbcad_face")
    return _default_face(thbcad_domain_name)


class DomainFactory:
    """Builds catalog domains with custom sizes: ``factory(name, **sizes)`` -> Boundary,
    ``factory.face(name, plane=None, **sizes)`` -> build123d Face, ``factory.sample(name, **sizes)`` ->
    DomainSample (points and corners); ``factory.names`` lists the catalog."""

    @property
    def names(self) -> list[str]:
        from thbcad import domains

        return list(domains.CATALOG)

    def __call__(self, name: str, **sizes: Any) -> Any:
        from thbcad import domains

        return domains.boundary(name, **sizes)

    def sample(self, name: str, **sizes: Any) -> Any:
        from thbcad import domains

        return domains.sample(name, **sizes)

    def face(self, name: str, plane: Any = None, **sizes: Any) -> Any:
        _require_build123d("thbcad_domain_factory.face")
        from thbcad import domains

        return domains.face(name, plane=plane, **sizes)


@pytest.fixture
def thbcad_domain_factory() -> DomainFactory:
    """Factory for catalog domains with custom sizes, e.g. ``thbcad_domain_factory("coastline", seed=3)``."""
    return DomainFactory()
