"""Every text file the project reads or writes names its encoding (issue 24).

Python's default text encoding is the locale's: ASCII in the C locale of a host started
by a service manager, a container or ``env -i`` (an embedded interpreter, a Python host
with ``PYTHONUTF8=0``), where a ``§`` in a unit.yaml then stops the unit. So a text-mode
``open``, ``Path.read_text``/``write_text``, ``io.TextIOWrapper``, a text-mode temporary
file or a ``subprocess`` call with ``text=True`` must say ``encoding=``. Checked on the
syntax tree of every ``.py`` file under the folders below.

What counts as text mode: no mode, or a mode without ``b``. ``x.open(...)`` is taken for
``Path.open`` when its first argument is absent or a mode string, and for an archive's
``open(member)`` (zipfile, tarfile: binary) otherwise; ``gzip``/``bz2``/``lzma.open`` are
text only with ``t`` in the mode.
"""
from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("telecosim", "fmus", "models", "orchestrator", "benchmarks", "tests", "docs")   # every .py of the repository
MODE = re.compile(r"^[rwxabt+U]+$")
COMPRESSED = {"gzip", "bz2", "lzma"}
TEMPFILES = {"NamedTemporaryFile", "TemporaryFile", "SpooledTemporaryFile"}


def _keyword(call: ast.Call, name: str):
    return next((k.value for k in call.keywords if k.arg == name), None)


def _has(call: ast.Call, name: str, position: int) -> bool:
    """The argument ``name`` is given, by keyword or at ``position`` (or through **kwargs)."""
    return (_keyword(call, name) is not None or len(call.args) > position
            or any(k.arg is None for k in call.keywords))


def _mode(call: ast.Call, position: int, default: str):
    """The mode string of the call, None when it is not a literal."""
    node = _keyword(call, "mode")
    if node is None and len(call.args) > position:
        node = call.args[position]
    if node is None:
        return default
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _is_text(mode, binary_default=False) -> bool:
    if mode is None:          # computed: cannot tell; the lint asks for the encoding anyway
        return True
    return ("t" in mode) if binary_default else ("b" not in mode)


def _is_true(node) -> bool:
    return isinstance(node, ast.Constant) and node.value is True


def _call_name(call: ast.Call) -> tuple[str | None, str | None]:
    """(receiver name or None, function name) of a call like ``f(...)`` or ``a.f(...)``."""
    func = call.func
    if isinstance(func, ast.Name):
        return None, func.id
    if isinstance(func, ast.Attribute):
        receiver = func.value.id if isinstance(func.value, ast.Name) else None
        return receiver, func.attr
    return None, None


def text_without_encoding(call: ast.Call) -> str | None:
    """What the call opens in text mode without an explicit encoding; None if it is fine."""
    receiver, name = _call_name(call)
    if name is None or _keyword(call, "encoding") is not None or any(k.arg is None for k in call.keywords):
        return None
    if _is_true(_keyword(call, "text")) or _is_true(_keyword(call, "universal_newlines")):
        return f"{name}(text=True)"
    if name == "open" and receiver in COMPRESSED:
        return f"{receiver}.open" if _is_text(_mode(call, 1, "rb"), binary_default=True) else None
    if name == "open" and receiver in (None, "io", "builtins"):
        return "open" if _is_text(_mode(call, 1, "r")) and not _has(call, "encoding", 3) else None
    if name == "fdopen" and receiver == "os":
        return "os.fdopen" if _is_text(_mode(call, 1, "r")) and not _has(call, "encoding", 3) else None
    if name == "open":        # Path.open(mode, buffering, encoding) or an archive's open(member)
        first = call.args[0] if call.args else None
        if first is not None and not (isinstance(first, ast.Constant) and isinstance(first.value, str)
                                      and MODE.match(first.value)):
            return None
        return ".open" if _is_text(_mode(call, 0, "r")) and not _has(call, "encoding", 2) else None
    if name == "read_text":
        return None if _has(call, "encoding", 0) else ".read_text"
    if name == "write_text":
        return None if _has(call, "encoding", 1) else ".write_text"
    if name == "TextIOWrapper":
        return None if _has(call, "encoding", 1) else "TextIOWrapper"
    if name in TEMPFILES:
        return name if _is_text(_mode(call, 0, "w+b")) and not _has(call, "encoding", 3) else None
    return None


def findings(source: str, filename: str = "<string>") -> list[str]:
    tree = ast.parse(source, filename)
    return [f"{filename}:{node.lineno}: {what} without encoding="
            for node in ast.walk(tree) if isinstance(node, ast.Call)
            for what in [text_without_encoding(node)] if what]


def project_files() -> list[Path]:
    return sorted(p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py")
                  if ".venv" not in p.parts and "__pycache__" not in p.parts)


def test_every_text_file_names_its_encoding():
    files = project_files()
    assert len(files) > 50, files   # the folders are there
    problems = [f for path in files
                for f in findings(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))]
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("code", [
    "open(p)", "open(p, 'w')", "open(p, mode='a+')", "io.open(p, 'r')", "os.fdopen(fd, 'w')",
    "Path(p).read_text()", "p.write_text(s)", "p.open()", "p.open('w')", "gzip.open(p, 'rt')",
    "subprocess.run(cmd, capture_output=True, text=True)", "check_output(cmd, universal_newlines=True)",
    "io.TextIOWrapper(buf)", "tempfile.NamedTemporaryFile('w')", "open(p, m)",
])
def test_the_lint_finds(code):
    assert findings(code), code


@pytest.mark.parametrize("code", [
    "open(p, 'rb')", "open(p, 'w', encoding='utf-8')", "open(p, 'r', -1, 'utf-8')", "p.open('rb')",
    "p.read_text(encoding='utf-8')", "p.read_text('utf-8')", "p.write_text(s, encoding='utf-8')",
    "p.read_bytes()", "zf.open('modelDescription.xml')", "zf.open(name, 'w')", "gzip.open(p)",
    "subprocess.run(cmd, text=True, encoding='utf-8')", "subprocess.run(cmd, capture_output=True)",
    "tempfile.NamedTemporaryFile()", "open(p, **kw)",
])
def test_the_lint_accepts(code):
    assert not findings(code), code


#: a process whose text encoding is ASCII: the C locale with Python's UTF-8 mode off
ASCII_ENV = {"PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}


@pytest.mark.parametrize("args", [["validate", "scenarios/experiment1.yaml"], ["list", "CameraController"]])
def test_the_cli_prints_in_an_ascii_locale(args):
    """What the commands print ('—', the '§' of a unit's description) is escaped where the
    locale cannot encode it, not a UnicodeEncodeError traceback."""
    code = "import sys; from telecosim.orchestrator.front.cli import main; sys.exit(main())"
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, cwd=ROOT, env=ASCII_ENV,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr.decode("ascii", "backslashreplace")
    assert b"Traceback" not in proc.stderr and b"\\u2014" in proc.stdout, (proc.stdout[:300], proc.stderr[-600:])
