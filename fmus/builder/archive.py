"""Writing an .fmu: a deterministic zip, replaced atomically.

Identical entries give identical bytes (sorted names, fixed timestamps and
permissions), and a reader never sees a half-written file (temp file in the
same folder, fsync, os.replace).
"""
from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path

ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_fmu_archive(path: Path, entries: dict[str, bytes]) -> Path:
    """Write `entries` (archive name -> bytes) to `path`; binaries/ entries are executable."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as raw:
            with zipfile.ZipFile(raw, "w") as zf:
                for name in sorted(entries):
                    info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.create_system = 3  # unix, so that the permission bits are meaningful
                    mode = 0o755 if name.startswith("binaries/") else 0o644
                    info.external_attr = (0o100000 | mode) << 16
                    zf.writestr(info, entries[name], compresslevel=9)
            raw.flush()
            os.fsync(raw.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
