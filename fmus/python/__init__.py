"""Python-backed units: one folder per unit, ``fmus/python/<Name>/{unit.yaml, unit.py}``.

``unit.yaml`` declares the interface (:mod:`fmus.spec`); ``unit.py`` defines
``class <Name>(fmus.pyunit.PyUnit)`` with ``setup()`` and ``step(t, h)``.
``fmus.python_build.build_python`` turns the folder into ``<Name>.fmu``
(pythonfmu runtime; ``export_shim.c`` is its FMI front end).
"""
