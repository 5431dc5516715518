"""The campaign's cases: each a scenario written as overrides over a base file, and each randomized
one a pure function of its seed (``--case haptic:17``, ``robot:3``, ``grid:0.4:0.3`` rerun one)."""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from telecosim.orchestrator.campaign.common import (HAPTIC_BASE, HAPTIC_SIGNALS, PARAM_SETS, PROJECT, ROBOT_BASE,
                                                    ROBOT_CLAIM_RT_S, dump_yaml, rnd)
from telecosim.orchestrator.campaign.case_runs import compose
from telecosim.orchestrator.core.network import LOSS_KINDS, LossModel


@dataclass
class Case:
    """One scenario of the campaign: an override document over a base scenario file."""

    kind: str                 # haptic | robot | grid | ...
    seed: int
    label: str                # what was drawn, in one line
    base: Path                # the scenario it extends
    over: dict                # the overrides (merged over the base as `extends:` does)
    info: dict = field(default_factory=dict)   # numbers for the tables (delay, loss, cue, ...)

    @property
    def spec(self) -> str:
        """What --case takes to rerun this case."""
        if self.kind == "grid":
            return f"grid:{self.info['delay']:g}:{self.info['loss']:g}"
        return f"{self.kind}:{self.seed}"

    @property
    def name(self) -> str:
        return f"{self.kind}_{self.seed:04d}" if self.kind in ("haptic", "robot") else self.over["name"]

    def document(self, folder: Path | None = None) -> dict:
        """The whole scenario: the base file (its `extends:` resolved) with the overrides merged
        in, mapping by mapping, except that a channel given here replaces the base's entirely."""
        return compose(self.base, self.over)

    def write(self, folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{self.name}.yaml"
        text = (f"# {self.kind} case, seed {self.seed}: {self.label}\n"
                f"# reproduce: python -m telecosim.orchestrator.campaign --case {self.spec}\n")
        path.write_text(text + dump_yaml(self.document(folder)), encoding="utf-8")
        return path

    def describe(self) -> str:
        return (f"{self.kind} case seed {self.seed}: {self.label}\n"
                f"reproduce: python -m telecosim.orchestrator.campaign --case {self.spec}\n"
                + "overrides of " + str(self.base.relative_to(PROJECT)) + ":\n"
                + dump_yaml(self.over))


# How often each loss model of the catalogue (orchestrator/core/network.py) is drawn (relative
# weights); a new model joins the random cases when it gets a weight here and a draw of its
# parameters in LOSS_PARAMETER_DRAWS.
LOSS_DRAW_WEIGHTS = {"none": 0.2, "bernoulli": 0.4, "gilbert_elliott": 0.4}
# telecosim new channel-model: LOSS_DRAW_WEIGHTS entries above this line
# The models drawn before issue 26, by one uniform of the case's own stream as then: those cases
# are unchanged. A model added later races them on a stream of its own (``_loss_kind``).
FIRST_LOSS_KINDS = ("none", "bernoulli", "gilbert_elliott")


def _gilbert_elliott(rng) -> dict:
    gb, bg = rnd(rng.uniform(0.01, 0.3)), rnd(rng.uniform(0.05, 0.5))
    lg, lb = rnd(rng.uniform(0.0, 0.2)), rnd(rng.uniform(0.5, 1.0))
    return {"p_good_to_bad": gb, "p_bad_to_good": bg, "loss_good": lg, "loss_bad": lb}


# Each model's parameters, drawn from the case's stream (Bernoulli and Gilbert–Elliott up to ~90 % loss).
LOSS_PARAMETER_DRAWS = {
    "none": lambda rng: {},
    "bernoulli": lambda rng: {"p": rnd(rng.uniform(0.0, 0.9))},
    "gilbert_elliott": _gilbert_elliott,
    # telecosim new channel-model: LOSS_PARAMETER_DRAWS entries above this line
}
assert set(LOSS_DRAW_WEIGHTS) == set(LOSS_KINDS) == set(LOSS_PARAMETER_DRAWS), \
    "every loss model of the catalogue has a draw weight and a draw of its parameters"


def _race_time(key: tuple, name: str, weight: float) -> float:
    """An exponential clock of rate ``weight`` on the stream of (``key``, ``name``): the lowest wins."""
    return float(np.random.default_rng([*key, zlib.crc32(name.encode())]).exponential()) / weight


def _loss_kind(rng, key: tuple) -> str:
    """The loss model of the channel ``key`` names (seed, case kind, link).

    The first models share one contestant of the race (their total weight), which then picks among
    them by one uniform of the case's stream, as before; each later model races on its own stream.
    So adding a model changes only the cases it wins (each with probability weight / total), and
    every draw of the others, those of the case's stream included, stays the same."""
    u = rng.random()
    first = {k: LOSS_DRAW_WEIGHTS[k] for k in FIRST_LOSS_KINDS}
    later = {k: w for k, w in LOSS_DRAW_WEIGHTS.items() if k not in first}
    if later:
        times = {k: _race_time(key, k, w) for k, w in later.items()}
        winner = min(times, key=times.get)
        if times[winner] < _race_time(key, "", sum(first.values())):
            return winner
    cdf = np.cumsum(list(first.values()))
    return FIRST_LOSS_KINDS[int(np.searchsorted(cdf / cdf[-1], u, side="right"))]


def random_network(rng, key: tuple, max_delay=1.0) -> tuple[dict, dict]:
    """A channel: delay 0–1 s (0 in 15 % of cases), jitter, fifo or reorder, a loss model of the
    catalogue (``_loss_kind``; ``key`` names the channel: seed, case kind, link) and its parameters.
    Returns (channel mapping, numbers for the table)."""
    delay = 0.0 if rng.random() < 0.15 else rnd(rng.uniform(0.0, max_delay))
    jitter = rnd(rng.uniform(0.0, delay)) if rng.random() < 0.7 else 0.0
    order = "reorder" if rng.random() < 0.4 else "fifo"
    kind = _loss_kind(rng, key)
    loss = {"model": kind, **LOSS_PARAMETER_DRAWS[kind](rng)}
    stationary = LossModel(**loss).stationary_loss()
    channel = {"delay": delay, "jitter": jitter, "order": order, "loss": loss}
    return channel, {"delay": delay, "jitter": jitter, "order": order, "loss_model": kind, "loss": rnd(stationary, 3)}


def _vec(rng, amplitude):
    return [rnd(v) for v in rng.uniform(-amplitude, amplitude, 4)]


def random_cue(rng, duration) -> tuple[dict, str]:
    """A cue f(t) [N] from benign to adversarial: steps, chirp, noise, sine, square, the sign
    flip at every packet (`alternating`), or a sum of two of them."""
    amplitude = float(rng.uniform(0.5, 5.0)) * (4.0 if rng.random() < 0.15 else 1.0)
    start = rnd(rng.uniform(0.0, 0.5 * duration)) if rng.random() < 0.3 else 0.0

    def one(kind):
        if kind == "steps":
            n = int(rng.integers(1, 5))
            times = sorted(rnd(t, 3) for t in rng.uniform(0.0, duration, n))
            return {"type": "steps", "times": times, "values": [_vec(rng, amplitude) for _ in times]}
        if kind == "chirp":
            return {"type": "chirp", "amplitude": _vec(rng, amplitude), "f0": rnd(rng.uniform(0.1, 2.0)),
                    "f1": rnd(rng.uniform(5.0, 50.0)), "duration": rnd(max(0.2, duration - start)), "start": start}
        if kind == "noise":
            return {"type": "noise", "std": rnd(amplitude), "start": start}
        if kind == "alternating":
            return {"type": "alternating", "amplitude": _vec(rng, amplitude), "start": start}
        if kind == "sine":
            return {"type": "sine", "amplitude": _vec(rng, amplitude), "frequency": rnd(rng.uniform(0.5, 30.0)),
                    "phase": rnd(rng.uniform(0, 2 * math.pi)), "start": start}
        if kind == "square":
            return {"type": "square", "amplitude": _vec(rng, amplitude), "frequency": rnd(rng.uniform(0.5, 10.0)),
                    "start": start}
        raise AssertionError(kind)

    kinds = ["steps", "chirp", "noise", "alternating", "sine", "square", "mixed"]
    kind = str(rng.choice(kinds, p=[0.16, 0.14, 0.14, 0.2, 0.12, 0.1, 0.14]))
    if kind == "mixed":
        a, b = rng.choice(kinds[:-1], size=2, replace=False)
        return {"type": "sum", "terms": [one(str(a)), one(str(b))]}, f"{a}+{b}"
    return one(kind), kind


def haptic_case(seed: int) -> Case:
    """A random haptic-only case (operator, device, PSPM; scripted cue over a random link)."""
    rng = np.random.default_rng([seed, 1])
    duration = rnd(rng.uniform(2.0, 4.0), 1)
    pset = str(rng.choice(["haptic_loop", "experiment1", "random"], p=[0.4, 0.3, 0.3]))
    if pset == "random":
        M, B, K = rnd(rng.uniform(0.1, 1.0)), rnd(rng.uniform(0.5, 8.0)), rnd(rng.uniform(20.0, 400.0), 1)
    else:
        M, B, K = PARAM_SETS[pset]
    B_pspm = B if rng.random() < 0.8 else rnd(B * rng.uniform(0.3, 1.0))
    x0 = _vec(rng, 0.03) if rng.random() < 0.2 else [0.0] * 4
    v0 = _vec(rng, 0.3) if rng.random() < 0.25 else [0.0] * 4
    E_init = float(rng.choice([0.0, 0.0, 0.0, 0.01, 0.01, 0.1, 1.0]))
    E_min = min(E_init, 0.005) if rng.random() < 0.15 else 0.0
    channel, net = random_network(rng, (seed, 1, 0))
    cue, cue_kind = random_cue(rng, duration)
    rate = float(rng.choice([0.001, 0.002, 0.005, 0.01, 0.02]))
    events = []
    for _ in range(int(rng.integers(1, 4))):
        events.append({"t": rnd(rng.uniform(0.05, 0.6 * duration), 3), "axis": int(rng.integers(0, 5)) or "all",
                       "move": rnd(rng.uniform(-0.06, 0.06)), "duration": rnd(rng.uniform(0.0, 0.5), 3)})
    if rng.random() < 0.6:
        t_let = rnd(rng.uniform(0.3, 0.8) * duration, 3)
        events.append({"t": t_let, "axis": "all", "letgo": True})
        if rng.random() < 0.4:
            events.append({"t": rnd(t_let + rng.uniform(0.1, 0.2 * duration), 3), "axis": "all", "grab": True})
    events.sort(key=lambda e: e["t"])
    over = {
        "name": f"haptic_{seed:04d}", "description": f"stability campaign haptic case, seed {seed}",
        "duration": duration, "seed": int(seed),
        "units": {
            "master": {"parameters": {"M": M, "B_M": B, "K_M": K, "x0": x0, "v0": v0}},
            "pspm": {"parameters": {"K_M": K, "B_M": B_pspm, "E_init": E_init, "E_min": E_min, "x0": x0,
                                    "enabled": True}},
            "operator": {"parameters": {"K_h": rnd(rng.uniform(50, 500), 1), "B_h": rnd(rng.uniform(0, 10)),
                                        "letgo_scale": rnd(rng.uniform(0, 0.05)), "x_d0": x0},
                         "script": events},
        },
        "channels": {"downlink": channel},
        "inputs": [{"to": "pspm.f", "rate": rate, "channel": "downlink", "counter": "pspm.packet_count",
                    "signal": cue}],
        "record": {"every": 0.001, "signals": HAPTIC_SIGNALS},
        "plots": [],
    }
    label = (f"delay={net['delay']:.3f}±{net['jitter']:.3f} {net['order']} loss={net['loss_model']}({net['loss']:.2f}) "
             f"cue={cue_kind} every {rate * 1e3:g} ms, device {pset} (M {M}, B {B}, K {K}), E0={E_init}"
             + (", v0≠0" if any(v0) else ""))
    info = {**net, "cue": cue_kind, "cue_rate_s": rate, "device": pset, "M": M, "B_M": B, "K_M": K,
            "B_pspm": B_pspm, "E_init": E_init, "duration_s": duration}
    return Case("haptic", seed, label, HAPTIC_BASE, over, info)


def robot_case(seed: int) -> Case:
    """A random short robot-cell case: random network on both links, a random push into the cue
    zone, a let-go and a grab (the cues are the cell's own, eq. 10)."""
    rng = np.random.default_rng([seed, 2])
    up, net_up = random_network(rng, (seed, 2, 0))
    down, net_down = random_network(rng, (seed, 2, 1))
    axis = int(rng.integers(1, 5))
    sign = float(rng.choice([-1.0, 1.0]))
    move = sign * (rnd(rng.uniform(0.01, 0.03)) if axis == 2 else rnd(rng.uniform(0.02, 0.05)))
    t0 = rnd(rng.uniform(0.5, 2.0), 2)
    t_let = rnd(rng.uniform(5.0, 8.0), 2)
    t_grab = rnd(t_let + rng.uniform(1.0, 2.5), 2)
    E_init = float(rng.choice([3.0, 3.0, 1.0, 10.0]))
    script = [{"t": t0, "axis": axis, "move": move, "duration": rnd(rng.uniform(0.2, 1.0), 2)},
              {"t": t_let, "axis": "all", "letgo": True},
              {"t": t_grab, "axis": "all", "grab": True},
              {"t": rnd(t_grab + 0.3, 2), "axis": "all", "move": 0.0, "duration": 1.0}]
    over = {"name": f"robot_{seed:04d}", "description": f"stability campaign robot case, seed {seed}",
            "seed": int(seed), "units": {"operator": {"script": script}, "pspm": {"parameters": {"E_init": E_init}}},
            "channels": {"uplink": up, "downlink": down}}
    label = (f"uplink {net_up['delay']:.3f}±{net_up['jitter']:.3f} {net_up['order']} {net_up['loss_model']}({net_up['loss']:.2f}), "
             f"downlink {net_down['delay']:.3f}±{net_down['jitter']:.3f} {net_down['order']} "
             f"{net_down['loss_model']}({net_down['loss']:.2f}), push axis {axis} {move:+.3f} m at {t0} s, "
             f"let go {t_let} s, E0={E_init}")
    info = {"delay": net_down["delay"], "loss": net_down["loss"], "uplink_delay": net_up["delay"],
            "round_trip_s": rnd(net_up["delay"] + net_down["delay"]),
            "uplink_loss": net_up["loss"], "jitter": net_down["jitter"], "order": net_down["order"],
            "loss_model": net_down["loss_model"], "cue": "cell (eq. 10)", "push_axis": axis, "push_m": move,
            "E_init": E_init}
    return Case("robot", seed, label, ROBOT_BASE, over, info)


def grid_case(delay: float, loss: float) -> Case:
    """robot_short with `delay` (jitter 10 %) and Bernoulli `loss` on both links."""
    ch = {"delay": float(delay), "jitter": rnd(0.1 * delay), "order": "fifo",
          "loss": {"model": "bernoulli", "p": float(loss)} if loss > 0 else {"model": "none"}}
    name = f"grid_d{int(round(delay * 1000)):04d}_l{int(round(loss * 100)):02d}"
    over = {"name": name, "description": f"robot_short over {delay} s, {loss:.0%} loss on both links",
            "channels": {"uplink": ch, "downlink": ch}}
    return Case("grid", 0, f"delay {delay} s ± {0.1 * delay:.3f}, Bernoulli loss {loss:.0%} on both links",
                ROBOT_BASE, over, {"delay": delay, "loss": loss, "round_trip_s": 2 * delay})


def parse_case_spec(spec: str) -> Case:
    kind, _, rest = spec.partition(":")
    if kind == "haptic":
        return haptic_case(int(rest))
    if kind == "robot":
        return robot_case(int(rest))
    if kind == "grid":
        d, _, l = rest.partition(":")
        return grid_case(float(d), float(l))
    raise ValueError(f"unknown case '{spec}' (haptic:SEED, robot:SEED, grid:DELAY:LOSS)")


def in_claim(case: Case) -> bool:
    """Is the case inside the domain where property 6 is claimed (round trip ≤ ROBOT_CLAIM_RT_S)?"""
    return case.info.get("round_trip_s", 0.0) <= ROBOT_CLAIM_RT_S + 1e-9
