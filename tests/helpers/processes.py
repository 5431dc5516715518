"""The process table as tests read it (Linux /proc): what a run left behind."""
from pathlib import Path

def worker_processes_of(parent: int, zombies: bool = True) -> set[int]:
    """Pids of the worker processes whose parent is ``parent`` (with the exited, unreaped ones unless told)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text(encoding="utf-8").rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if fields[1] == str(parent) and (zombies or fields[0] != "Z") and "frame_pipeline worker" in cmdline:
            found.add(int(stat.parent.name))
    return found
