"""Records: the mapping and sequence fields of a frozen dataclass made read-only once it is built, and a
quick copy of a record with some fields changed."""

from __future__ import annotations

import dataclasses
import functools
from types import MappingProxyType
from typing import Any, Iterable

__all__ = ["freeze_fields", "replaced"]


def freeze_fields(record: Any, mappings: Iterable[str] = (), sequences: Iterable[str] = ()) -> None:
    """Replace the named fields of a frozen dataclass instance (call it from ``__post_init__``) by read-only
    copies: every mapping by a ``MappingProxyType`` of a ``dict`` copy, every sequence by a ``tuple``; so a
    record handed out cannot be changed through a list or dict its caller still holds."""
    for name in sequences:
        object.__setattr__(record, name, tuple(getattr(record, name)))
    for name in mappings:
        object.__setattr__(record, name, MappingProxyType(dict(getattr(record, name))))


def replaced(record: Any, **changes: Any) -> Any:
    """``dataclasses.replace(record, **changes)`` for a dataclass without ``__post_init__`` (frozen or not): a
    shallow copy with the changed fields set, without calling ``__init__`` again (several times faster: the
    scaled quality reports of a split face's thousands of patches). Unknown field names raise TypeError, as
    ``replace`` does; a class with ``__post_init__`` goes through ``replace``."""
    cls = type(record)
    if hasattr(cls, "__post_init__") or not hasattr(record, "__dict__"):
        return dataclasses.replace(record, **changes)
    unknown = set(changes) - _field_names(cls)
    if unknown:
        raise TypeError(f"{cls.__name__} has no field(s) {', '.join(sorted(unknown))}")
    out = object.__new__(cls)
    out.__dict__.update(record.__dict__)
    out.__dict__.update(changes)  # past a frozen class's __setattr__, as dataclasses' own __init__ goes
    return out


@functools.lru_cache(maxsize=None)
def _field_names(cls: type) -> frozenset:
    return frozenset(f.name for f in dataclasses.fields(cls))
