"""Property 5: LTI passivity with python-control. The device admittance is passive; with the
spring anchored to a delayed copy of the device position (y = x(t − T), no PSPM) the port is
passive exactly while T ≤ T* = B / (0.2172 K) — found again by ispassive on Padé approximations
(bisection on T) and, in the time domain, by the sign of the mean port power at ω = 4.493/T."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from telecosim.orchestrator.campaign.common import PARAM_SETS, SINC_MIN, STABILITY, U_STAR, md_table, pyplot, say
from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.campaign.results import Results
from telecosim.orchestrator.campaign.case_runs import extend


def lti_admittance(M, B, K, T, order=6, gain=1.0):
    """Y(s) = s / (M s² + B s + K (1 − g e^{−sT})) with a Padé delay, in normalized time p = sT
    (Y(p/T) has the same passivity and is far better conditioned for the LMI)."""
    import control as ct
    num, den = ct.pade(1.0, order)
    num = np.pad(num, (len(den) - len(num), 0))
    device = np.array([M, B * T, K * T * T])
    N = np.polymul([T, 0.0], den)
    D = np.polymul(device, den) - K * T * T * gain * np.pad(num, (2, 0))[-len(np.polymul(device, den)):]
    return ct.minreal(ct.tf(N, D), verbose=False)


def lti_ispassive(M, B, K, T, order=6) -> bool:
    import warnings as _w

    import control as ct
    with _w.catch_warnings():
        _w.simplefilter("ignore")
        try:
            return bool(ct.ispassive(lti_admittance(M, B, K, T, order)))
        except (ValueError, ArithmeticError):
            return False


def lti_threshold(M, B, K, order=6, lo=None, hi=None, tol=2e-5) -> float:
    """The delay from which the Padé loop is not passive (bisection on ispassive)."""
    analytic = B / (SINC_MIN * K)
    lo = lo if lo is not None else 0.8 * analytic
    hi = hi if hi is not None else 1.2 * analytic
    if not lti_ispassive(M, B, K, lo, order) or lti_ispassive(M, B, K, hi, order):
        return float("nan")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if lti_ispassive(M, B, K, mid, order):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def lti_instability(M, B, K, order=6, lo=None, hi=None, tol=2e-5) -> float:
    """The delay from which the device alone (no hand) with y = x(t − T) is unstable: the
    rightmost pole of the Padé admittance crosses into the right half-plane (bisection)."""
    unstable = lambda T: float(np.max(np.real(lti_admittance(M, B, K, T, order).poles()))) > 0
    lo = lo if lo is not None else B / (SINC_MIN * K)
    hi = hi if hi is not None else 3 * lo
    if unstable(lo) or not unstable(hi):
        return float("nan")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return 0.5 * (lo + hi)


def re_admittance(M, B, K, T, w):
    """Re Y(jω) with the exact delay (and its impedance form Re Z = B + K sin(ωT)/ω)."""
    s = 1j * np.asarray(w)
    return np.real(s / (M * s ** 2 + B * s + K * (1 - np.exp(-s * T))))


def prop5_lti(res: Results, work: Path, full: bool, sets: dict | None = None):
    """python-control: the device admittance is passive; the delayed-set-point loop loses
    passivity at T* = B / (0.2172 K); time-domain runs measure the mean port power at ω = 4.493/T."""
    import control as ct
    for name, (M, B, K) in (sets or PARAM_SETS).items():
        device = bool(ct.ispassive(ct.tf([1.0, 0.0], [M, B, K])))
        negative = bool(ct.ispassive(ct.tf([1.0, 0.0], [M, -0.5, K])))
        analytic = B / (SINC_MIN * K)
        t0 = time.perf_counter()
        pade = {n: lti_threshold(M, B, K, n) for n in ((3, 4, 5, 6) if full else (3, 6))}
        lti_s = time.perf_counter() - t0
        unstable = lti_instability(M, B, K)
        res.add("p5", {"parameters": name, "M": M, "B_M": B, "K_M": K, "device_admittance_passive": device,
                       "negative_damping_passive": negative, "analytic_threshold_s": analytic,
                       **{f"pade{n}_threshold_s": v for n, v in pade.items()},
                       "unstable_alone_from_s": unstable, "lti_wall_s": lti_s})
        say(f"[5] {name}: device passive {device} (with B = -0.5: {negative}); delayed set-point loop "
            f"passive up to T* = {analytic * 1e3:.2f} ms analytic, Padé/ispassive "
            + ", ".join(f"order {n}: {v * 1e3:.2f} ms" for n, v in pade.items())
            + f"; the device alone is unstable from {unstable * 1e3:.2f} ms")
        # time domain: the lti_delayed_position scenario at delays around T*
        h = 0.001
        centre = int(round(analytic / h))
        offsets = range(-6, 7) if full else (-4, 4)
        for off in offsets:
            T = (centre + off) * h
            Teff = T + 0.5 * h
            w = U_STAR / Teff
            over = {"units": {"master": {"parameters": {"M": M, "B_M": B, "K_M": K}},
                              "echo": {"parameters": {"K_M": K}}, "pspm": {"parameters": {"K_M": K, "B_M": B}}},
                    "channels": {"uplink": {"delay": round(T, 6)}},
                    "inputs": [{"to": "master.tau_h", "signal": {"type": "sine", "amplitude": [1.0, 0, 0, 0],
                                                                 "frequency": round(w / (2 * math.pi), 6)}}]}
            run = extend(STABILITY / "lti_delayed_position.yaml", over, work, f"lti_{name}_{int(round(T * 1e4)):05d}")
            t, W = run.data[:, 0], run.get1("master.work_human")
            period = 2 * math.pi / w
            n_per = int((t[-1] - 7.0) / period)
            t1 = t[-1] - n_per * period
            W1 = np.interp(t1, t, W)
            power = float((W[-1] - W1) / (t[-1] - t1))
            predicted = 0.5 * float(re_admittance(M, B, K, Teff, w))
            res.add("p5_time", {"parameters": name, "delay_s": T, "effective_delay_s": Teff, "omega_rad_s": w,
                                "mean_power_W": power, "lti_mean_power_W": predicted,
                                "min_work_J": float(W.min()), "passive_in_run": bool(power >= 0)})
            say(f"[5] {name} time domain: T = {T * 1e3:.0f} ms, ω = {w:.2f} rad/s: mean power {power:+.3e} W "
                f"(LTI {predicted:+.3e} W)")
        pts = [r for r in res.rows["p5_time"] if r["parameters"] == name]
        res.rows["p5"][-1]["time_domain_threshold_s"] = _zero_crossing([r["delay_s"] for r in pts],
                                                                      [r["mean_power_W"] for r in pts])


def _zero_crossing(xs, ys):
    """First x where y goes from ≥ 0 to < 0, linearly interpolated (NaN if none)."""
    for (x0, y0), (x1, y1) in zip(zip(xs, ys), list(zip(xs, ys))[1:]):
        if y0 >= 0 > y1:
            return float(x0 + (x1 - x0) * y0 / (y0 - y1))
    return float("nan")


def _summary(res: Results) -> list[dict]:
    return [{"property": f"5 LTI threshold {r['parameters']}", "cases": 1,
             "passed": int(r["device_admittance_passive"] and not r["negative_damping_passive"]),
             "worst_margin": r["analytic_threshold_s"], "unit": "s (analytic T*)"} for r in res.rows.get("p5", [])]


def _figure(res: Results, out: Path) -> dict:
    if not res.rows.get("p5"):
        return {}
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    for (name, (M, B, K)), color in zip(PARAM_SETS.items(), ("tab:blue", "tab:orange")):
        Ts = np.linspace(0.02, 0.3, 300)
        w = np.logspace(-1, 3.5, 4000)
        minre = [B + K * np.min(np.sin(w * T) / w) for T in Ts]
        r = next(r for r in res.rows["p5"] if r["parameters"] == name)
        pade = {int(k[4:].split("_")[0]): v for k, v in r.items() if k.startswith("pade") and not math.isnan(v)}
        axes[0].plot(Ts * 1e3, minre, color=color,
                     label=f"{name} (M {M}, B {B}, K {K}): T* = {r['analytic_threshold_s'] * 1e3:.2f} ms\nPadé "
                           + "/".join(str(n) for n in pade) + " + ispassive: "
                           + "/".join(f"{v * 1e3:.2f}" for v in pade.values()) + " ms")
        axes[0].axvline(r["analytic_threshold_s"] * 1e3, color=color, ls="--", lw=0.8)
        axes[0].plot([v * 1e3 for v in pade.values()], [0] * len(pade), "|", ms=14, color=color)
        pts = [p for p in res.rows.get("p5_time", []) if p["parameters"] == name]
        if pts:
            axes[1].plot([p["delay_s"] * 1e3 for p in pts], [p["mean_power_W"] for p in pts], "o", color=color,
                         label=f"{name}: time domain")
            axes[1].plot([p["delay_s"] * 1e3 for p in pts], [p["lti_mean_power_W"] for p in pts], "-", color=color,
                         lw=0.8, label=f"{name}: ½F² Re Y(jω), exact delay T + h/2")
            axes[1].axvline(r["analytic_threshold_s"] * 1e3, color=color, ls="--", lw=0.8)
    axes[0].axhline(0, color="k", lw=0.8)
    axes[0].set_ylim(-15, 8)
    axes[0].legend(fontsize=7, loc="lower left")
    axes[0].set_xlabel("round-trip delay T [ms]")
    axes[0].set_ylabel("N·s/m")
    axes[0].set_title("y = x(t − T): min_ω Re Z(jω) = B + K min_ω sin(ωT)/ω (passive while ≥ 0);\n"
                      "dashed: analytic T*, ticks: Padé + ispassive thresholds", fontsize=8)
    axes[0].grid(alpha=0.3)
    axes[1].axhline(0, color="k", lw=0.8)
    axes[1].set_xlabel("channel delay T [ms]")
    axes[1].set_ylabel("mean port power F·v [W]")
    axes[1].set_title("force source at ω = 4.493/T: power into the port (< 0: not passive)", fontsize=9)
    axes[1].legend(fontsize=7)
    axes[1].grid(alpha=0.3)
    fig.savefig(out / "p5_lti.png", dpi=100)
    plt.close(fig)
    return {"p5": "p5_lti.png"}


def _report(res: Results, files: dict) -> list[str]:
    if not res.rows.get("p5"):
        return []
    L = ["## 5. LTI passivity (python-control)", "",
         md_table(res.rows["p5"], [k for k in res.rows["p5"][0] if k not in ("lti_wall_s",)]), ""]
    if res.rows.get("p5_time"):
        L += [md_table(res.rows["p5_time"], ["parameters", "delay_s", "omega_rad_s", "mean_power_W", "lti_mean_power_W",
                                             "min_work_J"]), ""]
    if "p5" in files:
        L += [f"![LTI]({files['p5']})", ""]
    return L


PROPERTY = Property(key="5", title="LTI passivity (python-control), delay threshold against the time domain",
                    part="5 LTI", run=lambda ctx: prop5_lti(ctx.results, ctx.work, ctx.full),
                    rows=_summary, figures=_figure, report=_report)
