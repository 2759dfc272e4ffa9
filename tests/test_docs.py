"""Every public module, class, function and method says what it is for."""

import importlib
import inspect
import pkgutil

import pytest

import concord
import gcs
import mission
import sitl

GENERATED = ("mission.dialect.concord",)


def _modules():
    for pkg in (mission, sitl, gcs, concord):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if info.name not in GENERATED and not info.name.endswith("__main__"):
                yield info.name


@pytest.mark.parametrize("name", sorted(_modules()))
def test_public_names_have_docstrings(name):
    module = importlib.import_module(name)
    missing = [] if module.__doc__ else [name]
    for attr, obj in vars(module).items():
        if attr.startswith("_") or getattr(obj, "__module__", None) != name:
            continue
        if inspect.isfunction(obj) or inspect.isclass(obj):
            if not inspect.getdoc(obj):
                missing.append(attr)
            if inspect.isclass(obj):
                missing += [
                    f"{attr}.{m}"
                    for m, f in vars(obj).items()
                    if not m.startswith("_") and inspect.isfunction(f) and not inspect.getdoc(f)
                ]
    assert not missing, f"undocumented in {name}: {missing}"
