"""The options of a split run, shared by ``telecosim run --split`` and ``python -m telecosim.orchestrator.split run``.

Each option is checked here, once, before anything is written: a bad value is ``BadInput`` (exit 2)
naming the option and what it expects. A timeout must be a finite number of seconds > 0 (NaN would
turn a watchdog off: every comparison with it is false), a priority must be one the OS has, and the
options that only act in real time (``--rt-priority``, ``--nice``) are refused without ``--realtime``
rather than applied to a run that does not pace itself.
"""
from __future__ import annotations

import argparse
import math
import os
import socket

from telecosim.errors import BadInput

MAX_TIMEOUT_S = 86400.0        # a day: longer is a watchdog that never fires
NICE_RANGE = (-20, 19)


def check_seconds(what: str, value) -> float:
    """A timeout: a finite number of seconds, 0 < s <= a day; ``BadInput`` naming ``what`` otherwise."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not 0 < value <= MAX_TIMEOUT_S:
        raise BadInput(f"{what}: expected a finite number of seconds > 0 and at most {MAX_TIMEOUT_S:g}, "
                       f"got {value!r}")
    return float(value)


def seconds(text: str) -> float:
    """argparse type: ``check_seconds`` of a command-line value."""
    try:
        return check_seconds("", float(text))
    except (ValueError, BadInput):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0 and at most "
                                         f"{MAX_TIMEOUT_S:g}, got {text!r}") from None


def whole(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def device_address(text: str) -> tuple[str, int]:
    """argparse type: ``HOST:PORT`` (or ``:PORT``, meaning 127.0.0.1) of a device on UDP/IPv4."""
    host, colon, port = text.rpartition(":")
    if not colon or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT with a port from 1 to 65535, got {text!r}")
    host = host or "127.0.0.1"
    try:
        socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as e:
        raise argparse.ArgumentTypeError(f"{text!r}: host {host!r} has no IPv4 address ({e})") from None
    return host, int(port)


def force_limit(text: str):
    """argparse type: ``N`` or ``N,N,N,N`` (N, Nm on the roll), checked by the bridge's own rule
    (``device.force_limits``: finite, > 0); a number or a list of 4."""
    # lazy: ~25 ms at each CLI start (its parser loads this module); cycle: device imports seconds from here
    from telecosim.orchestrator.split.device import AXES, force_limits
    try:
        values = [float(v) for v in text.split(",")]
        if len(values) not in (1, AXES):
            raise ValueError
        force_limits(values)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or N,N,N,N: a force limit in N (Nm on the roll) per axis, "
                                         f"each finite and > 0, got {text!r}") from None
    return values[0] if len(values) == 1 else values


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The split run's options (``--realtime`` and ``--out`` are the caller's). Defaults are None, so that
    ``telecosim run`` can refuse one given without ``--split``."""
    p.add_argument("--sides", nargs="+", metavar="SIDE=UNIT,UNIT",
                   help="the two sides and their units (default: the scenario's sides:, else inferred)")
    p.add_argument("--peer-timeout", type=seconds, metavar="S",
                   help="a silent peer has stalled after S s (default 3)")
    p.add_argument("--device", type=device_address, metavar="HOST:PORT",
                   help="drive the MasterDevice unit by a device on UDP (docs/split.md) and drop the Operator")
    p.add_argument("--device-timeout", type=seconds, metavar="S",
                   help="with --device: stop the run when the device has been silent this long (default 0.1 s)")
    p.add_argument("--device-force-limit", type=force_limit, metavar="N|N,N,N,N",
                   help="with --device: the most force the bridge commands per axis, N (Nm on the roll; "
                   "default 10): the device's continuous rating")
    p.add_argument("--no-pin", action="store_true", default=None,
                   help="real time: do not pin the haptic side to the last CPU and the other side to the rest")
    p.add_argument("--rt-priority", type=whole, metavar="N",
                   help="real time: run the haptic side SCHED_FIFO at priority N, the robot side at N-1 and the "
                   "processes its units start (the Vision worker) at N-2 (needs CAP_SYS_NICE)")
    p.add_argument("--nice", type=whole, metavar="N", help="real time: nice the haptic side by N (negative: "
                   "higher priority; needs CAP_SYS_NICE)")


SPLIT_ONLY = ("sides", "peer_timeout", "device", "device_timeout", "device_force_limit", "no_pin", "rt_priority",
              "nice")


def given(args) -> list[str]:
    """The split options given on the command line, as they are spelled there."""
    return ["--" + name.replace("_", "-") for name in SPLIT_ONLY if getattr(args, name, None) is not None]


def sides(items) -> dict | None:
    if not items:
        return None
    out = {}
    for item in items:
        name, eq, units = item.partition("=")
        if not eq or not name:
            raise BadInput(f"--sides: expected SIDE=UNIT,UNIT (e.g. operator=master,pspm,operator), got {item!r}")
        if name in out:
            raise BadInput(f"--sides: side {name!r} is given twice")
        out[name] = [u for u in units.split(",") if u]
    return out


def check_scheduling(realtime: bool, rt_priority, nice) -> None:
    """``--rt-priority`` and ``--nice`` act on a run paced in real time only, within the OS's ranges."""
    for option, value in (("--rt-priority", rt_priority), ("--nice", nice)):
        if value is not None and not realtime:
            raise BadInput(f"{option} acts on a run paced in real time only: add --realtime")
    if rt_priority is not None:
        low, high = _fifo_range()
        if isinstance(rt_priority, bool) or not isinstance(rt_priority, int) or not low <= rt_priority <= high:
            raise BadInput(f"--rt-priority: expected a SCHED_FIFO priority from {low} to {high}, got {rt_priority!r}")
    if nice is not None and (isinstance(nice, bool) or not isinstance(nice, int)
                             or not NICE_RANGE[0] <= nice <= NICE_RANGE[1]):
        raise BadInput(f"--nice: expected a niceness from {NICE_RANGE[0]} to {NICE_RANGE[1]}, got {nice!r}")


def check_run(realtime=False, rt_priority=None, nice=None, peer_timeout=None, device=None,
              init_timeout=None) -> None:
    """Every option of a split run that the library takes (the command line's and the Python API's)."""
    check_scheduling(realtime, rt_priority, nice)
    if peer_timeout is not None:
        check_seconds("--peer-timeout", peer_timeout)
    if init_timeout is not None:
        check_seconds("init_timeout", init_timeout)
    if device and "timeout" in device:
        check_seconds("--device-timeout", device["timeout"])
    if device and "force_limit" in device:
        # lazy: ~25 ms at each CLI start (its parser loads this module); cycle: device imports seconds from here
        from telecosim.orchestrator.split.device import force_limits
        try:
            force_limits(device["force_limit"])
        except ValueError as e:
            raise BadInput(str(e)) from None


def run_options(args) -> dict:
    """The keyword arguments of ``run_split_to_folder`` from parsed options; ``BadInput`` if they conflict."""
    realtime = bool(getattr(args, "realtime", False))
    check_scheduling(realtime, args.rt_priority, args.nice)
    for option, value in (("--device-timeout", args.device_timeout), ("--device-force-limit", args.device_force_limit)):
        if value is not None and args.device is None:
            raise BadInput(f"{option} is an option of a device: give --device HOST:PORT too")
    options = {"sides": sides(args.sides), "realtime": realtime, "rt_priority": args.rt_priority,
               "nice": args.nice, "pin": False if args.no_pin else None}
    if args.peer_timeout is not None:
        options["peer_timeout"] = args.peer_timeout
    if args.device is not None:
        # lazy: ~25 ms at each CLI start (its parser loads this module); cycle: device imports seconds from here
        from telecosim.orchestrator.split.device import DEFAULT_TIMEOUT_S
        host, port = args.device
        options["device"] = {"host": host, "port": port,
                             "timeout": DEFAULT_TIMEOUT_S if args.device_timeout is None else args.device_timeout}
        if args.device_force_limit is not None:
            options["device"]["force_limit"] = args.device_force_limit
    return options


def _fifo_range() -> tuple[int, int]:
    try:
        return os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    except (AttributeError, OSError):
        return 1, 99
