"""Python-backed units: one folder per unit, ``fmus/<role>/<Name>/{unit.yaml, unit.py}``.

``unit.yaml`` declares the interface (:mod:`telecosim.fmus.spec`); ``unit.py`` defines
``class <Name>(telecosim.fmus.fmi_python.pyunit.PyUnit)`` with ``setup()`` and ``step(t, h)``.
``telecosim.fmus.builder.python.build_python`` turns the folder into ``<Name>.fmu``
(pythonfmu runtime; ``export_shim.c`` is its FMI front end).
"""
