"""telecosim: FMI co-simulation of visual shared-control telemanipulation (Abi-Farraj et al., IROS 2016).

The one import name of the project. Its parts, each a subpackage (the repository's top-level folders):

- :mod:`telecosim.models` -- the maths: the paper's equations, the robot, vision (numpy, Pinocchio, DART, OpenCV);
- :mod:`telecosim.fmus` -- the units, one declaration each, grouped by role (``operator_side``, ``network``,
  ``robot_side``), their two FMI layers (``fmi_c``, ``fmi_python``) and their build (``builder``);
- :mod:`telecosim.orchestrator` -- the FMI master (``core``), FMU import and export (``fmi``), post-processing
  (``post``), the front end (``front``), the split run (``split``) and the stability campaign (``campaign``);
- :mod:`telecosim.errors` -- the error hierarchy and exit codes every layer raises;
- :mod:`telecosim.paths` -- where the project's files are and where builds go.

The Python API (``docs/api.md``) is :func:`load`, :func:`run`, :func:`open_run` and :func:`sweep`, with their
:class:`Run` and :class:`Sweep` (defined in :mod:`telecosim.api`). Importing ``telecosim`` loads nothing else:
the Python FMUs bundle this package's parts, and a run imports only what it uses.
"""
import os as _os

# In a checkout the parts are the repository's top-level folders (setup.py maps them into the package for an
# install): the package's search path then takes in the checkout, so that a checkout runs as it stands, with
# or without an editable install (python -c from its root, a benchmark run in another checkout's tree).
_CHECKOUT = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
if _os.path.isfile(_os.path.join(_CHECKOUT, "pyproject.toml")) and _CHECKOUT not in __path__:
    __path__.append(_CHECKOUT)

_API = ("load", "run", "open_run", "sweep", "Run", "Sweep")
__all__ = list(_API)


def __getattr__(name):          # the API on first use (PEP 562): `import telecosim` stays cheap
    if name in _API:
        from telecosim import api         # lazy: the API's modules load on first use
        return getattr(api, name)
    raise AttributeError(f"module 'telecosim' has no attribute {name!r}")
