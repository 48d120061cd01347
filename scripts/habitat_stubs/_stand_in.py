"""Helpers for the import-only stand-ins in this folder (see read_habitat_dataset.py).

habitat-lab imports habitat-sim's compiled modules (and a few heavy binary packages) at package
import time, but its dataset and episode classes never call them. A stand-in module answers any
attribute with a placeholder class, so that `import habitat` and the class definitions that name
simulator types succeed; using a placeholder for real work does nothing useful.
"""

import sys
import types


class _PlaceholderType(type):
    def __getattr__(cls, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _PlaceholderType(name, (Placeholder,), {})


class Placeholder(metaclass=_PlaceholderType):
    """Any class or value of a stood-in module; accepts any arguments."""

    def __init__(self, *args, **kwargs):
        pass


def stand_in(module_name, *submodules):
    """Makes `module_name` (already being imported) and its dotted `submodules` stand-ins."""

    def make(name):
        module = sys.modules.get(name) or types.ModuleType(name)

        def __getattr__(attr):
            if attr.startswith("__"):
                raise AttributeError(attr)
            return module.__dict__.setdefault(attr, _PlaceholderType(attr, (Placeholder,), {}))

        module.__getattr__ = __getattr__
        if not hasattr(module, "__path__"):
            module.__path__ = []
        sys.modules[name] = module
        return module

    make(module_name)
    for sub in submodules:
        parent = module_name
        for part in sub.split("."):
            child = make(f"{parent}.{part}")
            setattr(sys.modules[parent], part, child)
            parent = child.__name__
