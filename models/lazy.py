"""Modules imported on first use.

OpenCV takes about 0.17 s to import. The master's process imports the Vision unit's code even when
its frames are computed in a worker process (``worker: 2``) and never touches OpenCV itself, so the
modules that use it name it through :func:`lazy_module` instead of a top-level ``import cv2``.
"""
from __future__ import annotations

import importlib
import types


class _LazyModule(types.ModuleType):
    """Stands for a module until an attribute is read; then imports it and takes over its namespace."""

    def __getattr__(self, attr):
        module = importlib.import_module(self.__name__)
        self.__dict__.update(vars(module))       # later reads are plain attribute lookups
        return getattr(module, attr)


def lazy_module(name: str) -> types.ModuleType:
    """The module ``name``, imported when one of its attributes is first read (an ImportError then)."""
    return _LazyModule(name)
