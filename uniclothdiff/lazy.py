"""Lazy package exports (PEP 562): `from uniclothdiff.perception import X` imports X's module on first use,
so importing one light module of a package (perception.fusion, planning.planner) does not import the
package's heavy ones (the ray caster, the simulator)."""
from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, str]):
    """(__getattr__, __dir__) for a package whose name -> submodule table is exports."""

    def __getattr__(name: str):
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        globals_ = importlib.import_module(package).__dict__
        globals_[name] = value
        return value

    def __dir__():
        return sorted({*importlib.import_module(package).__dict__, *exports})

    return __getattr__, __dir__
