"""thbcad.frozen: read-only fields of frozen records, and ``replaced``, the quick ``dataclasses.replace``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pytest

from thbcad.frozen import freeze_fields, replaced


@dataclass(frozen=True)
class _Frozen:
    a: float
    b: np.ndarray
    c: str = "x"


@dataclass
class _Plain:
    a: float
    b: list = field(default_factory=list)


@dataclass(frozen=True)
class _Checked:
    a: float
    seen: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.seen.append(self.a)


def test_replaced_equals_dataclasses_replace():
    for record, changes in ((_Frozen(1.0, np.arange(3)), {"a": 2.0}), (_Plain(1.0, [1]), {"b": [2], "a": 3.0})):
        quick, slow = replaced(record, **changes), dataclasses.replace(record, **changes)
        assert type(quick) is type(record) and quick is not record
        for f in dataclasses.fields(record):
            assert getattr(quick, f.name) is getattr(slow, f.name)  # the same objects: a shallow copy
        assert getattr(record, "a") == 1.0  # the original unchanged
    frozen = replaced(_Frozen(1.0, np.arange(3)), a=5.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        frozen.a = 6.0  # still frozen
    with pytest.raises(TypeError, match="no field"):
        replaced(_Plain(1.0), z=1)


def test_replaced_runs_post_init_where_the_class_has_one():
    seen: list = []
    replaced(_Checked(1.0, seen), a=2.0)
    assert seen == [1.0, 2.0]


def test_freeze_fields_makes_copies_that_cannot_be_changed():
    @dataclass(frozen=True)
    class Record:
        items: tuple
        table: dict

        def __post_init__(self) -> None:
            freeze_fields(self, mappings=("table",), sequences=("items",))

    items, table = [1, 2], {"k": 1}
    r = Record(items, table)
    items.append(3)
    table["k"] = 2
    assert r.items == (1, 2) and r.table["k"] == 1
    with pytest.raises(TypeError):
        r.table["k"] = 3
