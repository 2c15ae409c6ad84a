"""Dataclasses with a hand-written __init__ (init=False: `make fast` compiles those natively)
take exactly their fields, in order, with the fields' defaults, and store every one of them."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
from types import ModuleType
from typing import Any

import pytest

PACKAGES = ("wmr_drive.core", "drivers", "sim_bus")


def _modules() -> list[ModuleType]:
    found = []
    for name in PACKAGES:
        package = importlib.import_module(name)
        found.append(package)
        for info in pkgutil.walk_packages(package.__path__, prefix=f"{name}."):
            found.append(importlib.import_module(info.name))
    return found


def _explicit_init_dataclasses() -> list[type]:
    classes: dict[str, type] = {}
    for module in _modules():
        for obj in vars(module).values():
            if (isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == module.__name__
                    and not obj.__dataclass_params__.init):  # type: ignore[attr-defined]
                classes[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return [classes[k] for k in sorted(classes)]


CLASSES = _explicit_init_dataclasses()


def test_the_hot_per_cycle_classes_have_one() -> None:
    names = {c.__name__ for c in CLASSES}
    assert {"CycleInputs", "CycleOutputs", "CycleSample", "WheelFeedback", "Reference", "TrackingErrors"} <= names


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__qualname__)
def test_the_init_matches_the_fields(cls: type) -> None:
    fields = dataclasses.fields(cls)
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    assert [p.name for p in params] == [f.name for f in fields]
    values: dict[str, Any] = {}
    for index, (param, f) in enumerate(zip(params, fields, strict=True)):
        if f.default is not dataclasses.MISSING:
            assert param.default == f.default, f.name
        elif f.default_factory is not dataclasses.MISSING:
            assert param.default is None, f.name  # None: a fresh default_factory() per instance
        else:
            assert param.default is inspect.Parameter.empty, f.name
        values[f.name] = object() if index % 2 else (index,)  # distinct sentinels of two kinds
    obj = cls(**values)
    for f in fields:
        assert getattr(obj, f.name) is values[f.name], f.name


@pytest.mark.parametrize("cls", [c for c in CLASSES if all(
    f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    for f in dataclasses.fields(c))], ids=lambda c: c.__qualname__)
def test_the_defaults_are_the_fields_defaults(cls: type) -> None:
    a, b = cls(), cls()
    for f in dataclasses.fields(cls):
        if f.default_factory is not dataclasses.MISSING:
            assert getattr(a, f.name) == f.default_factory()
            if isinstance(getattr(a, f.name), list):
                assert getattr(a, f.name) is not getattr(b, f.name), f.name  # never shared
        else:
            assert getattr(a, f.name) == f.default, f.name
