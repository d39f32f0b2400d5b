"""Docstring meta-test: the public library API is documented in numpydoc form.

The public API is :data:`PUBLIC_API`: the modules README.md and docs/ point a user to, and
the ones a stage or a script is written against (the manifest, what a stage receives and
returns, the runner, the artefact reader, the controllers, the identification and the DAQ
link).  Like python-control's ``docstrings_test.py``, this walks the ``__all__`` of each of
them, parses each docstring with numpydoc's ``docscrape`` and fails on

* a public module without ``__all__``, or a public function/class defined in the module
  that ``__all__`` leaves out (so nothing escapes the check by not being listed);
* a public function, method or class without a docstring;
* a parameter of the signature that the ``Parameters`` section does not document, and a
  documented parameter the signature does not have.

Classes document their constructor in the class docstring (numpydoc's convention).
pydantic models document each field with ``Field(description=...)`` (it is what the
manifest's JSON Schema shows) or in the class docstring; dataclasses and named tuples
document their fields in ``Parameters`` or ``Attributes``.

Every other module only needs a docstring, and a docstring (a line is enough) on each
public function and class it defines: numpydoc sections on a three-line helper are noise.
The CLI (``hydrocli.cli``, ``hydrocli.__main__``) is documented by ``--help``, not here.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import warnings
from collections.abc import Callable, Iterator
from types import ModuleType
from typing import Any

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc, NumpyDocString
from pydantic import BaseModel

import hydrocli

NOT_LIBRARY_API = {"hydrocli.__main__", "hydrocli.cli"}

#: The modules held to numpydoc: what README.md and docs/ name, and what stages and scripts
#: are written against.
PUBLIC_API = {
    "hydrocli.errors",
    "hydrocli.manifest",
    "hydrocli.outputs",
    "hydrocli.staleness",
    "hydrocli.runner",
    "hydrocli.sources",
    "hydrocli.executors",
    "hydrocli.export",
    "hydrocli.paper",
    "hydrocli.plant.linear",
    "hydrocli.plant.nonlinear",
    "hydrocli.control.pid",
    "hydrocli.control.bppid",
    "hydrocli.control.design",
    "hydrocli.control.kernels",
    "hydrocli.control.metrics",
    "hydrocli.control.store",
    "hydrocli.ident.design",
    "hydrocli.daq.protocol",
    "hydrocli.daq.messages",
    "hydrocli.daq.framing",
    "hydrocli.stages.base",
    "hydrocli.stages.physics",
    "hydrocli.stages.datagen.design",
    "hydrocli.stages.tune.stage",
    "hydrocli.stages.identify.stage",
}


def public_modules() -> list[str]:
    """Every importable module of the package except private ones and the CLI."""
    names = ["hydrocli"]
    for info in pkgutil.walk_packages(hydrocli.__path__, "hydrocli."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(set(names) - NOT_LIBRARY_API)


DOCUMENTED = sorted(PUBLIC_API)
OTHERS = [m for m in public_modules() if m not in PUBLIC_API]


# --------------------------------------------------------------------------- the checker
def _doc(obj: Any, kind: type[NumpyDocString]) -> NumpyDocString:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpydoc warns on malformed sections
        return kind(obj)


def _names(section: list[Any]) -> set[str]:
    """Parameter names of a numpydoc section (``a, b : float`` documents both)."""
    out: set[str] = set()
    for p in section:
        out |= {n.strip().lstrip("*") for n in p.name.split(",")}
    return out


def _signature_names(fn: Callable[..., Any], skip_first: bool) -> list[str]:
    params = list(inspect.signature(fn).parameters.values())
    if skip_first and params:
        params = params[1:]
    return [p.name for p in params]


def _check_parameters(where: str, signature: list[str], documented: set[str]) -> Iterator[str]:
    for name in signature:
        if name not in documented:
            yield f"{where}: parameter {name!r} is not documented"
    for name in sorted(documented - set(signature)):
        yield f"{where}: documents {name!r}, which is not a parameter"


def check_function(where: str, fn: Callable[..., Any], skip_first: bool = False) -> list[str]:
    """Problems with the docstring of a function or method (empty list: none)."""
    if not inspect.getdoc(fn):
        return [f"{where}: no docstring"]
    doc = _doc(fn, FunctionDoc)
    return list(
        _check_parameters(where, _signature_names(fn, skip_first), _names(doc["Parameters"]))
    )


def _field_names(cls: type) -> list[str] | None:
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls) if f.init]
    if issubclass(cls, tuple) and hasattr(cls, "_fields"):
        return list(cls._fields)
    return None


def _own_methods(cls: type) -> Iterator[tuple[str, str, Any]]:
    """``(name, kind, function)`` of the public methods and properties ``cls`` defines."""
    fields = _field_names(cls) or []  # a dataclass field's default may be a function
    for name, attr in vars(cls).items():
        if name.startswith("_") or name.startswith("model_") or name in fields:
            continue
        if isinstance(attr, property):
            yield name, "property", attr.fget
        elif isinstance(attr, staticmethod):
            yield name, "static", attr.__func__
        elif isinstance(attr, classmethod):
            yield name, "method", attr.__func__
        elif inspect.isfunction(attr):
            yield name, "method", attr


def _own_init(cls: type) -> bool:
    """Whether ``cls`` itself defines ``__init__`` (not typing's Protocol machinery)."""
    init = vars(cls).get("__init__")
    return getattr(init, "__qualname__", "") == f"{cls.__qualname__}.__init__"


def _generated_doc(cls: type) -> bool:
    """Whether ``cls.__doc__`` is the signature :func:`dataclasses.dataclass` makes up."""
    return dataclasses.is_dataclass(cls) and (cls.__doc__ or "").startswith(f"{cls.__name__}(")


def check_class(where: str, cls: type) -> list[str]:
    """Problems with a class docstring, its constructor and its public methods."""
    if not cls.__doc__ or not inspect.getdoc(cls) or _generated_doc(cls):
        return [f"{where}: no docstring"]
    doc = _doc(cls, ClassDoc)
    documented = _names(doc["Parameters"]) | _names(doc["Attributes"])
    problems: list[str] = []
    if issubclass(cls, BaseModel):
        for name, info in cls.model_fields.items():
            own = name in vars(cls).get("__annotations__", {})
            if own and not info.description and name not in documented:
                problems.append(f"{where}: field {name!r} has no description")
    elif (fields := _field_names(cls)) is not None:
        problems += [
            f"{where}: field {n!r} is not documented" for n in fields if n not in documented
        ]
    elif _own_init(cls):
        sig = _signature_names(vars(cls)["__init__"], skip_first=True)
        problems += _check_parameters(where, sig, _names(doc["Parameters"]))
    for name, kind, fn in _own_methods(cls):
        if kind == "property":
            problems += [] if inspect.getdoc(fn) else [f"{where}.{name}: no docstring"]
        else:
            problems += check_function(f"{where}.{name}", fn, skip_first=kind == "method")
    return problems


def _defined_here(mod: ModuleType) -> list[str]:
    return [
        name
        for name, obj in vars(mod).items()
        if not name.startswith("_")
        and (inspect.isfunction(obj) or inspect.isclass(obj))
        and obj.__module__ == mod.__name__
    ]


def check_module(mod: ModuleType) -> list[str]:
    """Every problem of a module: ``__all__`` and each listed function and class."""
    if not hasattr(mod, "__all__"):
        return [f"{mod.__name__}: no __all__"]
    problems = [
        f"{mod.__name__}.{n}: public but not in __all__"
        for n in _defined_here(mod)
        if n not in mod.__all__
    ]
    for name in mod.__all__:
        obj = getattr(mod, name)
        where = f"{mod.__name__}.{name}"
        if inspect.isclass(obj):
            problems += check_class(where, obj)
        elif inspect.isfunction(obj):
            problems += check_function(where, obj)
    return problems


def check_has_docstrings(mod: ModuleType) -> list[str]:
    """A module outside the public API: its docstring and a line on each public definition."""
    problems = [] if inspect.getdoc(mod) else [f"{mod.__name__}: no module docstring"]
    for name in _defined_here(mod):
        obj = getattr(mod, name)
        if not inspect.getdoc(obj) or (inspect.isclass(obj) and _generated_doc(obj)):
            problems.append(f"{mod.__name__}.{name}: no docstring")
    return problems


# --------------------------------------------------------------------------- the tests
@pytest.mark.parametrize("name", DOCUMENTED)
def test_public_api_module_is_documented(name: str) -> None:
    problems = check_module(importlib.import_module(name))
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("name", OTHERS)
def test_every_other_module_has_its_docstrings(name: str) -> None:
    problems = check_has_docstrings(importlib.import_module(name))
    assert not problems, "\n".join(problems)


def test_public_api_lists_only_real_modules() -> None:
    assert PUBLIC_API <= set(public_modules()), PUBLIC_API - set(public_modules())


# the checker itself must catch what it claims to catch
def _undocumented(gain: float, period: float) -> float:
    """Scale a gain.

    Parameters
    ----------
    gain : float
        The gain.
    sample_time : float
        Not a parameter of this function.
    """
    return gain * period


def _good(gain: float, *, period: float = 1.0) -> float:
    """Scale a gain.

    Parameters
    ----------
    gain : float
        The gain [V/N].
    period : float, optional
        Sample period [s].

    Returns
    -------
    float
    """
    return gain * period


class _Sensor:
    """A force sensor.

    Parameters
    ----------
    gain : float
        Sensitivity [V/N].
    """

    def __init__(self, gain: float, offset: float) -> None:
        self.gain = gain

    def read(self, force: float) -> float:
        return self.gain * force


def test_checker_flags_undocumented_and_phantom_parameters() -> None:
    problems = check_function("f", _undocumented)
    assert problems == [
        "f: parameter 'period' is not documented",
        "f: documents 'sample_time', which is not a parameter",
    ]
    assert check_function("g", _good) == []
    assert check_function("h", lambda x: x) == ["h: no docstring"]


def test_checker_flags_constructor_and_methods() -> None:
    assert check_class("S", _Sensor) == [
        "S: parameter 'offset' is not documented",
        "S.read: no docstring",
    ]


@dataclasses.dataclass
class _Undocumented:
    gain: float


def test_checker_does_not_take_a_dataclass_signature_for_a_docstring() -> None:
    assert check_class("U", _Undocumented) == ["U: no docstring"]


def test_checker_flags_a_module_without_all() -> None:
    mod = ModuleType("hydrocli.fake")
    assert check_module(mod) == ["hydrocli.fake: no __all__"]
    mod.__all__ = []  # type: ignore[attr-defined]
    _good.__module__, saved = "hydrocli.fake", _good.__module__
    try:
        mod.good = _good  # type: ignore[attr-defined]
        assert check_module(mod) == ["hydrocli.fake.good: public but not in __all__"]
    finally:
        _good.__module__ = saved
