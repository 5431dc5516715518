"""What each run would otherwise repeat for every FMU it names, kept per FMU content: the checked model
description and the extracted folder (docs/orchestrator.md, "Caches").

Both are keyed by the SHA-256 of the archive's bytes, read and hashed on every run (~0.1 ms for a C unit): a
rebuilt or replaced FMU is a new key, whatever its name, size or time, so nothing is ever taken for another
content. ``TELECOSIM_FMU_CACHE=0`` turns both off (every run reads, checks and extracts as if for the first time).

Trust. An FMU is code, and so is what the cache holds (the binaries, a Python unit's sources, the description the
master sizes its buffers by). Whoever can write an FMU runs code anyway; the cache must not admit anyone else.
It is used only in folders that nobody but the running user can write (owned by them, no group or other write
bit: the project's build/cache next to build/fmus, or the user's cache), otherwise it is bypassed; whoever can
write there can already change the FMUs, the project or the user's own files. Within that, every extracted
folder is checked before each use against the manifest written when it was extracted (each file's size and
SHA-256, nothing more, nothing else, no links): a folder changed since (an edit, a unit that writes into its
folder, a half-copied tree) is never loaded, it is extracted again. Descriptions are plain JSON decoded into
fmpy's model-description classes only: no code runs from the cache.

Folders in use are never removed: a run holds a shared lock (flock) on each folder it loads from until it ends;
a folder is replaced or pruned only under an exclusive lock taken without waiting. New folders are extracted
into a temporary folder beside them and renamed into place, so concurrent runs (a sweep's workers) see a whole
folder or none. Several instances of one FMU in a process each get their own copy (``<sha>-0``, ``<sha>-1``):
a shared library is loaded once per file, and each instance keeps the library image it had before the cache.
"""
from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
import stat
import tempfile
import threading
import time
from pathlib import Path

from telecosim import paths

ENV = "TELECOSIM_FMU_CACHE"
FORMAT = 1                      # of the files below; a change makes new keys
DESCRIPTIONS, EXTRACTED = "descriptions", "extracted"
MANIFEST, FILES = "manifest.json", "fmu"
KEEP_DESCRIPTIONS = 256         # the most recently used kept; the others pruned when a new one is written
KEEP_FOLDERS = 32               # extracted folders (an FMU of ours: 0.1-1.4 MB)
STALE_S = 3600                  # a temporary folder left this long by a process that died is removed


def enabled() -> bool:
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "off", "no", "false")


def archive_digest(fmu_path: Path) -> tuple[str, bytes]:
    """(the SHA-256 of the archive's bytes, the bytes)."""
    data = Path(fmu_path).read_bytes()
    return hashlib.sha256(data).hexdigest(), data


# ------------------------------------------------------------------------------------- folders only we can write

def _private(st: os.stat_result) -> bool:
    return st.st_uid == os.geteuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def cache_root() -> Path:
    """The folder of both caches: ``build/cache`` in a checkout, else the user's cache (telecosim.paths)."""
    return paths.cache_dir() / "cache"


def _cache_folder(kind: str) -> Path | None:
    """``cache_root()/<kind>``, made if missing; None (no cache) unless it and its parent are folders only this
    user can write."""
    folder = cache_root() / kind
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        try:
            folder.mkdir(mode=0o755)
        except FileExistsError:
            pass
        return folder if all(stat.S_ISDIR(st.st_mode) and _private(st)
                             for st in (os.lstat(folder.parent), os.lstat(folder))) else None
    except OSError:
        return None


def _prune(folder: Path, keep: int, remove) -> None:
    """Remove (``remove(path) -> bool``) all but the ``keep`` most recently used entries, and temporary ones
    left by a process that died."""
    entries, now = [], time.time()
    for entry in os.scandir(folder):
        try:
            used = _used(Path(entry.path))
        except OSError:
            continue
        if entry.name.startswith("."):
            if now - used > STALE_S:
                _remove_tree(Path(entry.path))
        else:
            entries.append((used, entry.path))
    for _, path in sorted(entries, reverse=True)[keep:]:
        remove(Path(path))


def _used(path: Path) -> float:
    """When the entry was last used (a folder's manifest, a description's file: touched on each use)."""
    manifest = path / MANIFEST
    return os.lstat(manifest if path.is_dir() and manifest.exists() else path).st_mtime


def _remove_tree(path: Path) -> None:
    """A file, or a tree whose folders were made read-only (their write bit given back first)."""
    try:
        if path.is_symlink() or not path.is_dir():
            path.unlink()
            return
        os.chmod(path, 0o700)
        for folder, dirs, _ in os.walk(path):           # a link is listed, not followed: rmtree unlinks it
            for d in dirs:
                if not os.path.islink(os.path.join(folder, d)):
                    os.chmod(os.path.join(folder, d), 0o700)
        shutil.rmtree(path, ignore_errors=True)
    except OSError:
        pass


# ------------------------------------------------------------------------------------- checked model descriptions

def model_description(fmu_path: Path, read, code: tuple[Path, ...]):
    """(``read(fmu_path)``'s model description, the archive's SHA-256), from the cache when this content was read
    and checked before by the same ``code`` (the files whose checks ``read`` makes) and fmpy."""
    digest = archive_digest(fmu_path)[0]
    folder = _cache_folder(DESCRIPTIONS) if enabled() else None
    if folder is None:
        return read(fmu_path), digest
    key = hashlib.sha256("\n".join((str(FORMAT), digest, _code_digest(code))).encode()).hexdigest()
    path = folder / f"{key}.json"
    md = _load_description(path)
    if md is not None:
        return md, digest
    before = os.stat(fmu_path)
    md = read(fmu_path)
    after = os.stat(fmu_path)
    if _same_file(before, after) and archive_digest(fmu_path)[0] == digest:   # what was read is what was hashed
        _store_description(folder, path, md, digest)
    return md, digest


def _same_file(a: os.stat_result, b: os.stat_result) -> bool:
    return (a.st_dev, a.st_ino, a.st_size, a.st_mtime_ns, a.st_ctime_ns) == \
        (b.st_dev, b.st_ino, b.st_size, b.st_mtime_ns, b.st_ctime_ns)


_CODE: dict = {}


def _code_digest(code: tuple[Path, ...]) -> str:
    """The checks' own files and fmpy's model-description reader (its classes are what the JSON holds), once per
    process: a changed check or fmpy makes new keys."""
    if code not in _CODE:
        from importlib.util import find_spec
        fmpy = find_spec("fmpy")
        files = [*code, Path(fmpy.origin).with_name("model_description.py")]
        digest = hashlib.sha256()
        for file in files:
            digest.update(Path(file).read_bytes())
        _CODE[code] = digest.hexdigest()
    return _CODE[code]


def _load_description(path: Path):
    try:
        with open(path, "rb") as f:
            if not _private(os.fstat(f.fileno())):
                return None
            document = json.loads(f.read())
        md = decode(document["objects"])
        os.utime(path)
        return md
    except Exception:  # noqa: BLE001 — missing, unreadable, not ours or not a description: read the FMU
        return None


def _store_description(folder: Path, path: Path, md, digest: str) -> None:
    try:
        objects = encode(md)
    except TypeError:
        return                                   # something JSON would not give back as it is: not kept
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump({"format": FORMAT, "fmu": digest, "objects": objects}, f, separators=(",", ":"))
        os.replace(tmp, path)
        _prune(folder, KEEP_DESCRIPTIONS, _remove_tree)
    except OSError:
        pass


# The objects a checked description is made of, and the functions fmpy keeps on a variable (its _python_type).
_FUNCTIONS = {"float": float, "int": int, "bool": bool, "str": str, "bytes.fromhex": bytes.fromhex}
_SCALARS = (str, int, float, bool, type(None))


def _classes() -> dict:
    from fmpy import model_description as m
    names = ("Category", "DefaultExperiment", "CoSimulation", "ModelExchange", "ScheduledExecution",
             "PreProcessorDefinition", "SourceFileSet", "BuildConfiguration", "Dimension", "Item", "SimpleType",
             "DisplayUnit", "Unit", "BaseUnit", "VariableAlias", "ModelVariable", "Unknown", "ModelDescription")
    return {name: getattr(m, name) for name in names}


_FIELDS: dict = {}


def _fields(cls) -> list[tuple[str, str, object]]:
    """(attribute, its __init__ argument, its default: a value or a factory) of an fmpy class."""
    if cls not in _FIELDS:
        import attrs
        _FIELDS[cls] = [(a.name, a.alias, a.default) for a in attrs.fields(cls) if a.init]
    return _FIELDS[cls]


def _is_default(value, default) -> bool:
    if hasattr(default, "factory"):
        default = default.factory() if not default.takes_self else object()
    return type(value) is type(default) and value == default


def encode(md) -> list:
    """The object graph of ``md`` as JSON values: ``[[class, {argument: value}], ...]``, object 0 the root, each
    fmpy object by the __init__ arguments that are not their default; a reference is ``{"ref": index}`` (shared
    objects stay shared), a tuple ``{"tuple": [...]}``. Raises TypeError for anything else (then nothing is kept)."""
    classes, objects, index = _classes(), [], {}

    def value(v):
        if type(v) in _SCALARS:
            return v
        if type(v) is list:
            return [value(x) for x in v]
        if type(v) is tuple:
            return {"tuple": [value(x) for x in v]}
        for name, function in _FUNCTIONS.items():
            if v is function or (callable(v) and v == function):
                return {"function": name}
        return {"ref": ref(v)}

    def ref(obj):
        if id(obj) not in index:
            name = type(obj).__name__
            if name == "ArrayElement":
                attributes = dict(vars(obj))
            elif classes.get(name) is type(obj):
                import attrs
                if len(_fields(type(obj))) != len(attrs.fields(type(obj))):
                    raise TypeError(f"{name} has attributes __init__ does not set")
                attributes = {alias: getattr(obj, field) for field, alias, default in _fields(type(obj))
                              if not _is_default(getattr(obj, field), default)}
            else:
                raise TypeError(f"{name} is not a model-description object")
            index[id(obj)] = len(objects)
            slot = [name, None]
            objects.append(slot)
            slot[1] = {k: value(v) for k, v in attributes.items()}
        return index[id(obj)]

    ref(md)
    return objects


def decode(objects: list):
    """The model description ``encode`` gave, made of fmpy's classes (and fmu_loader's ArrayElement) only."""
    classes = _classes()
    made = []
    for name, _ in objects:
        if name == "ArrayElement":
            from telecosim.orchestrator.fmi.fmu_loader import ArrayElement   # lazy: fmu_loader imports fmpy (~30 ms)
            made.append(object.__new__(ArrayElement))
        else:
            made.append(object.__new__(classes[name]))

    def value(v):
        if type(v) is list:
            return [x if type(x) in _SCALARS else value(x) for x in v]
        if type(v) is dict:
            (kind, inner), = v.items()
            return made[inner] if kind == "ref" else tuple(value(x) for x in inner) if kind == "tuple" \
                else _FUNCTIONS[inner] if kind == "function" else _refuse(kind)
        if type(v) not in _SCALARS:
            raise TypeError(type(v).__name__)
        return v

    for obj, (name, attributes) in zip(made, objects):
        arguments = {k: v if type(v) in _SCALARS else value(v) for k, v in attributes.items()}
        if name == "ArrayElement":
            obj.__dict__.update(arguments)
        else:
            type(obj).__init__(obj, **arguments)      # the defaults (fresh lists) for the rest
    return made[0]


def _refuse(kind):
    raise KeyError(kind)


# ------------------------------------------------------------------------------------- extracted folders

class UnitFolders:
    """The folders one simulation's units are loaded from: leased from the cache, else private temporary ones
    (the cache off or not usable). ``close`` ends the leases and removes the private folders."""

    def __init__(self):
        self._leases: list[_Lease] = []
        self._tmp: tempfile.TemporaryDirectory | None = None

    def folder(self, fmu_path: Path, digest: str | None, name: str) -> Path:
        """The unit's extracted FMU; ``digest``: the SHA-256 its description was checked under (None: now's)."""
        from telecosim.orchestrator.fmi.fmu_loader import safe_extract   # lazy: fmu_loader imports fmpy (~30 ms)
        if enabled():
            lease = lease_folder(Path(fmu_path), digest)
            if lease is not None:
                self._leases.append(lease)
                return lease.path
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="telecosim-fmus-")
        return safe_extract(fmu_path, Path(self._tmp.name) / name)

    def close(self) -> None:
        for lease in self._leases:
            lease.release()
        self._leases.clear()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


_IN_USE: dict[str, set[int]] = {}     # digest -> copies leased in this process
_IN_USE_LOCK = threading.Lock()


class _Lease:
    def __init__(self, entry: Path, fd: int, digest: str, copy: int):
        self.path, self._fd, self._key = entry / FILES, fd, (digest, copy)

    def __del__(self):                              # a simulation never closed: its lease ends with it
        try:
            self.release()
        except Exception:  # noqa: BLE001 — at the interpreter's exit the lock may be gone: the fd closes anyway
            pass

    def release(self) -> None:
        if getattr(self, "_fd", None) is not None:
            os.close(self._fd)                      # ends the shared lock
            self._fd = None
            with _IN_USE_LOCK:
                _IN_USE.get(self._key[0], set()).discard(self._key[1])


def lease_folder(fmu_path: Path, digest: str | None) -> _Lease | None:
    """The cached folder of this content for this process's next instance of it, extracted if missing or
    changed; None if the cache is not usable here (its folder not private, an entry in use and changed)."""
    root = _cache_folder(EXTRACTED)
    if root is None:
        return None
    data = None
    if digest is None:
        digest, data = archive_digest(fmu_path)
    with _IN_USE_LOCK:
        taken = _IN_USE.setdefault(digest, set())
        copy = next(k for k in range(len(taken) + 1) if k not in taken)
        taken.add(copy)
    entry = root / f"{digest}-{copy}"
    try:
        for _ in range(3):
            lease = _open_lease(entry, digest, copy)
            if lease is not None:
                return lease
            data = _extract_entry(fmu_path, digest, data, root, entry)
    except BaseException:
        with _IN_USE_LOCK:
            taken.discard(copy)
        raise
    with _IN_USE_LOCK:
        taken.discard(copy)
    return None


def _open_lease(entry: Path, digest: str, copy: int) -> _Lease | None:
    """A shared lock on ``entry`` if it is there, whole and unchanged; None if not (a changed one is removed when
    nobody holds it)."""
    try:
        fd = os.open(entry, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except (FileNotFoundError, NotADirectoryError):
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)
        held, there = os.fstat(fd), os.lstat(entry)
        if (held.st_dev, held.st_ino) == (there.st_dev, there.st_ino) and _private(held) \
                and verify(entry, digest):
            try:
                os.utime(entry / MANIFEST, follow_symlinks=False)     # used now (pruning keeps the recent)
            except OSError:
                pass
            return _Lease(entry, fd, digest, copy)
    except FileNotFoundError:
        pass
    os.close(fd)
    _remove_entry(entry)
    return None


def _extract_entry(fmu_path: Path, digest: str, data: bytes | None, root: Path, entry: Path) -> bytes:
    """Extract the archive (its bytes, which must have ``digest``) into a temporary folder in ``root``, read-only,
    with its manifest, and rename it to ``entry`` unless another process did first."""
    from telecosim.orchestrator.fmi.fmu_loader import BadFmu, safe_extract   # lazy: fmu_loader imports fmpy (~30 ms)
    if data is None:
        found, data = archive_digest(fmu_path)
        if found != digest:
            raise BadFmu(f"{fmu_path}: changed since the scenario was checked (its SHA-256 is another): "
                         "run it again")
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=root))
    try:
        files = safe_extract(fmu_path, tmp / FILES, data=data)
        _read_only(files)
        manifest = {"format": FORMAT, "fmu": digest, **scan(files)}
        (tmp / MANIFEST).write_text(json.dumps(manifest, sort_keys=True), encoding="utf-8")
        os.chmod(tmp / MANIFEST, 0o444)
        try:
            os.rename(tmp, entry)
        except OSError as e:
            if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
            _remove_tree(tmp)                        # another process's folder is there: that one is used
    except BaseException:
        _remove_tree(tmp)
        raise
    _prune(root, KEEP_FOLDERS, _remove_entry)
    return data


def _read_only(folder: Path) -> None:
    for path, dirs, files in os.walk(folder, topdown=False):
        for name in files:                              # plain files: safe_extract writes no links
            os.chmod(os.path.join(path, name), 0o444)
        os.chmod(path, 0o555)


def _remove_entry(entry: Path) -> bool:
    """Remove an extracted folder nobody holds (an exclusive lock taken without waiting): renamed out of the way
    first, so that no one finds it half removed."""
    try:
        fd = os.open(entry, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False                              # in use: left alone
    try:
        aside = Path(tempfile.mkdtemp(prefix=".trash-", dir=entry.parent))
        os.rename(entry, aside / "entry")
    except OSError:
        os.close(fd)
        return False
    os.close(fd)
    _remove_tree(aside)
    return True


def scan(folder: Path) -> dict:
    """{"dirs": [relative paths], "files": {relative path: [size, sha256]}} of a tree of plain folders and files,
    none writable; ValueError for anything else (a link, a device, a writable entry, another owner's)."""
    dirs, files = [], {}
    pending = [("", folder)]
    while pending:
        prefix, path = pending.pop()
        with os.scandir(path) as entries:
            for e in entries:
                st = e.stat(follow_symlinks=False)
                rel = prefix + e.name
                if st.st_uid != os.geteuid() or st.st_mode & 0o222:
                    raise ValueError(f"{rel}: writable or not ours")
                if stat.S_ISDIR(st.st_mode):
                    dirs.append(rel)
                    pending.append((rel + "/", e.path))
                elif stat.S_ISREG(st.st_mode):
                    with open(e.path, "rb") as f:
                        files[rel] = [st.st_size, hashlib.sha256(f.read()).hexdigest()]
                else:
                    raise ValueError(f"{rel}: neither a folder nor a file")
    return {"dirs": sorted(dirs), "files": files}


def verify(entry: Path, digest: str) -> bool:
    """Whether ``entry`` holds exactly what its manifest says was extracted from the archive ``digest``."""
    try:
        with open(entry / MANIFEST, "rb") as f:
            if not _private(os.fstat(f.fileno())):
                return False
            manifest = json.loads(f.read())
        return (manifest.get("format") == FORMAT and manifest.get("fmu") == digest
                and {"format": FORMAT, "fmu": digest, **scan(entry / FILES)} == manifest)
    except (OSError, ValueError):
        return False
