"""Frozen records: the mapping and sequence fields of a frozen dataclass made read-only once it is built."""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, Iterable

__all__ = ["freeze_fields"]


def freeze_fields(record: Any, mappings: Iterable[str] = (), sequences: Iterable[str] = ()) -> None:
    """Replace the named fields of a frozen dataclass instance (call it from ``__post_init__``) by read-only
    copies: every mapping by a ``MappingProxyType`` of a ``dict`` copy, every sequence by a ``tuple``; so a
    record handed out cannot be changed through a list or dict its caller still holds."""
    for name in sequences:
        object.__setattr__(record, name, tuple(getattr(record, name)))
    for name in mappings:
        object.__setattr__(record, name, MappingProxyType(dict(getattr(record, name))))
