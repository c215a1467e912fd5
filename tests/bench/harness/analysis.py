"""Equal-time comparisons from the sweep rows, and the plots.

Error falls roughly as 1/time for an unbiased estimator, so each configuration's
curve is interpolated (and, past its ends, extrapolated) in log-log space
between its measured points. "relMSE at time T" is read off that curve;
"time to reach relMSE e" is its inverse, None when the curve never gets there
(a biased configuration levels off)."""
import math
from pathlib import Path


def curves(rows: list[dict]) -> dict[tuple[str, str], list[tuple[float, float]]]:
    out: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for r in rows:
        if r["relmse"] > 0 and r["seconds"] > 0:
            out.setdefault((r["integrator"], r["config"]), []).append((r["seconds"], r["relmse"]))
    return {k: sorted(v) for k, v in out.items()}


def _segment(points: list[tuple[float, float]], x: float, by_time: bool) -> tuple[float, float, float, float]:
    """The log-log segment used for x: the one containing it, or the nearest end segment."""
    lp = [(math.log(t), math.log(e)) for t, e in points]
    if not by_time:  # search by error, which falls along the curve
        lp = [(b, a) for a, b in lp]
        lp.sort()
    for i in range(len(lp) - 1):
        if lp[i][0] <= x <= lp[i + 1][0]:
            return (*lp[i], *lp[i + 1])
    return (*lp[0], *lp[1]) if x < lp[0][0] else (*lp[-2], *lp[-1])


def error_at(points: list[tuple[float, float]], t: float) -> float:
    if len(points) == 1:
        return points[0][1] * points[0][0] / t
    x0, y0, x1, y1 = _segment(points, math.log(t), True)
    slope = (y1 - y0) / (x1 - x0) if x1 != x0 else -1.0
    slope = min(slope, 0.0)  # a noisy segment never makes the error grow with time
    return math.exp(y0 + slope * (math.log(t) - x0))


def time_to(points: list[tuple[float, float]], e: float) -> float | None:
    if len(points) == 1:
        return points[0][0] * points[0][1] / e
    x = math.log(e)
    x0, y0, x1, y1 = _segment(points, x, False)  # x: log error, y: log time
    if x1 == x0:
        return None
    slope = (y1 - y0) / (x1 - x0)  # d log t / d log e: negative when error falls with time
    if slope >= 0:
        return None
    best = min(p[1] for p in points)
    if e < best and (points[-1][1] >= points[-2][1] * 0.97):
        return None  # the curve has levelled off above e
    return math.exp(y0 + slope * (x - x0))


def equal_time(rows: list[dict]) -> dict:
    """Best configuration per integrator at the scene's equal time T (the default
    PT's time at 32 spp, or its largest budget), and the PT/PM ratios."""
    c = curves(rows)
    ref_row = next((r for r in rows if r["integrator"] == "pt" and r["config"] == "default" and r["units"] == 32),
                   None) or max((r for r in rows if r["integrator"] == "pt" and r["config"] == "default"),
                                key=lambda r: r["units"])
    t = ref_row["seconds"]
    at_t = {k: error_at(v, t) for k, v in c.items() if len(v) >= 1}
    best = {}
    for integrator in ("pt", "pm"):
        cand = {k: e for k, e in at_t.items() if k[0] == integrator}
        if cand:
            k = min(cand, key=cand.get)
            best[integrator] = {"config": k[1], "relmse_at_T": cand[k]}
    out = {"T": t, "at_T": {f"{k[0]}:{k[1]}": e for k, e in at_t.items()}, "best": best}
    if "pt" in best and "pm" in best:
        out["pt_over_pm_relmse"] = best["pt"]["relmse_at_T"] / best["pm"]["relmse_at_T"]
        pt_default_e = at_t[("pt", "default")]
        t_pm = time_to(c[("pm", best["pm"]["config"])], pt_default_e)
        t_pm_default = time_to(c[("pm", "default")], pt_default_e) if ("pm", "default") in c else None
        out["pm_time_to_pt_error"] = t_pm
        out["pm_time_ratio"] = t_pm / t if t_pm else None
        out["pm_default_time_ratio"] = t_pm_default / t if t_pm_default else None
    return out


def plot_scene(path: Path, scene: str, rows: list[dict], T: float | None = None, noise: float | None = None) -> bool:
    """Error against time, log-log, one curve per configuration; False without matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    colors = plt.get_cmap("tab20").colors
    for i, ((integrator, config), pts) in enumerate(sorted(curves(rows).items())):
        ts, es = zip(*pts)
        style = "-" if integrator == "pt" else "--"
        width = 2.4 if config == "default" else 1.1
        ax.plot(ts, es, style, marker="o" if integrator == "pt" else "s", ms=3, lw=width, color=colors[i % 20],
                label=f"{integrator} {config}")
    if T:
        ax.axvline(T, color="grey", lw=0.8, ls=":")
    if noise:
        ax.axhline(noise, color="black", lw=0.8, ls="-.", label="reference noise (unresolved below)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("render time (s on 2 dedicated cores: CPU seconds / 2)")
    ax.set_ylabel("relMSE (eps = 1e-2)")
    ax.set_title(f"{scene}: error against time (solid: pt, dashed: pm)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True
