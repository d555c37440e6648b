"""Every parameter of the public API is documented: each function (and each class that is not
a dataclass) that a package offers in its ``__all__`` names every parameter of its signature in
the numpydoc ``Parameters`` section of its docstring, as python-control's docstring test asks."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re

import pytest

#: The packages whose ``__all__`` is the public API.
PACKAGES = ("pam_arm_common", "pam_arm_sim", "pam_arm_control", "pam_arm_reference",
            "pam_arm_bag", "pam_arm_live", "pam_arm_analysis", "pam_arm_analysis.loop",
            "pam_arm_analysis.sweeps", "pam_arm_analysis.paper", "pam_arm_analysis.report")
_SECTION = re.compile(r"^\s*Parameters\s*\n\s*-{3,}\s*\n(.*?)"
                      r"(?:\n\s*\n\s*[A-Z][a-z]+\s*\n\s*-{3,}|\Z)", re.S | re.M)
_ENTRY = re.compile(r"^\s{0,8}([A-Za-z_*][\w*]*(?:\s*,\s*[A-Za-z_*][\w*]*)*)\s*(?::|$)", re.M)


def documented(doc: str) -> set[str]:
    """The names the ``Parameters`` section of a numpydoc docstring describes."""
    found = _SECTION.search(doc or "")
    if found is None:
        return set()
    names: set[str] = set()
    for entry in _ENTRY.finditer(found.group(1)):
        names.update(n.strip().lstrip("*") for n in entry.group(1).split(","))
    return names


def parameters(obj) -> list[str]:
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        signature = inspect.signature(target)
    except (TypeError, ValueError):
        return []
    return [p.name for p in signature.parameters.values()
            if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def public_callables():
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if inspect.isfunction(obj) or (inspect.isclass(obj)
                                           and not dataclasses.is_dataclass(obj)
                                           and not issubclass(obj, BaseException)
                                           and "__init__" in vars(obj)):
                yield f"{package}.{name}", obj


CALLABLES = dict(public_callables())


@pytest.mark.parametrize("name", sorted(CALLABLES))
def test_every_parameter_is_documented(name):
    obj = CALLABLES[name]
    names = parameters(obj)
    missing = [p for p in names if p not in documented(inspect.getdoc(obj) or "")]
    assert not missing, f"{name}: parameters {missing} not in the docstring's Parameters section"
