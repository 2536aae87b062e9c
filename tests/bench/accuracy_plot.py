"""The accuracy report's picture and summary, from the CSVs ``accuracy.py`` writes.

``plot(folder)`` -> ``accuracy.png``: (a) median and (b) 95th-percentile error against
bake time, log-log, one curve per SH order across ray counts (solid: the HDRI's bright
lights taken out and lit exactly, the default; dashed: everything in the SH), Cycles'
curve across sample counts beside them and AUTO's choice at the defaults marked; (c)
bounces: error against time, both ways; (d) the sun problem: 95th-percentile error by
order on the sun HDRIs, with each ringing window and with the lights extracted.
``summary(folder, seconds, run)`` -> ``accuracy.md``: what the plot says, and the points an
artist should use. Errors are per-vertex |PRT - Cycles| over the mean radiance; a
curve's point is the median over every (model, HDRI) scene of that statistic.
"""

from __future__ import annotations

import csv
import math
import os
import pathlib

import numpy as np

SUN_HDRIS = ("sunrise", "sunset")
LIGHTS, SH_ONLY = "prt+lights", "prt"  # the methods: bright lights extracted (the default), or not


def _read(path: pathlib.Path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _num(rows, key):
    return np.array([float(r[key]) for r in rows])


def _curve(rows, by):
    """{value of ``by``: (median seconds, median of error_median, median of error_p95)}."""
    out = {}
    for value in sorted({int(r[by]) for r in rows}):
        pick = [r for r in rows if int(r[by]) == value]
        out[value] = (float(np.median(_num(pick, "seconds"))), float(np.median(_num(pick, "error_median"))),
                      float(np.median(_num(pick, "error_p95"))))
    return out


def _split(rows, method=LIGHTS):
    """(PRT shadow-grid rows of ``method``: bounces 0, Cycles rows)."""
    return ([r for r in rows if r["method"] == method and int(r["bounces"]) == 0],
            [r for r in rows if r["method"] == "cycles"])


def plot(folder: pathlib.Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _read(folder / "accuracy.csv")
    auto = _read(folder / "accuracy_auto.csv")
    windows = _read(folder / "accuracy_windows.csv")
    shadow_grid, cycles = _split(rows)
    sh_only, _ = _split(rows, SH_ONLY)
    fig, axes = plt.subplots(2, 2, figsize=(13, 10))
    for ax, stat, title in ((axes[0, 0], 1, "(a) median error"), (axes[0, 1], 2, "(b) 95th-percentile error")):
        colours = matplotlib.colormaps["viridis"]
        orders = sorted({int(r["order"]) for r in shadow_grid})
        for i, order in enumerate(orders):
            colour = colours(i / max(len(orders) - 1, 1))
            plain = _curve([r for r in sh_only if int(r["order"]) == order], "rays")
            ax.plot([v[0] for v in plain.values()], [100 * v[stat] for v in plain.values()], "--", color=colour,
                    alpha=0.5, lw=1)
            curve = _curve([r for r in shadow_grid if int(r["order"]) == order], "rays")
            xs, ys = [v[0] for v in curve.values()], [100 * v[stat] for v in curve.values()]
            ax.plot(xs, ys, "o-", color=colour, label=f"PRT order {order}")
            if i == len(orders) - 1:
                for rays, x, y in zip(curve, xs, ys, strict=True):
                    ax.annotate(f"{rays} rays", (x, y), textcoords="offset points", xytext=(4, -10), fontsize=7)
        ax.plot([], [], "-", color="grey", label="solid: bright lights exact")
        ax.plot([], [], "--", color="grey", lw=1, label="dashed: everything in the SH")
        if cycles:
            curve = _curve(cycles, "rays")
            xs, ys = [v[0] for v in curve.values()], [100 * v[stat] for v in curve.values()]
            hdris = sorted({r["hdri"] for r in cycles})
            which = "" if set(hdris) >= {r["hdri"] for r in shadow_grid} else f", {', '.join(hdris)}"
            ax.plot(xs, ys, "s--", color="tab:red", label=f"Cycles bake{which} (per lighting)")
            for samples, x, y in zip(curve, xs, ys, strict=True):
                ax.annotate(f"{samples} spp", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7,
                            color="tab:red")
        for method, face, label in ((LIGHTS, "tab:orange", "AUTO (defaults)"), (SH_ONLY, "none", "AUTO, SH only")):
            pick = [r for r in auto if r["method"] == method]
            if pick:
                key = ("error_median", "error_p95")[stat - 1]
                x, y = float(np.median(_num(pick, "seconds"))), 100 * float(np.median(_num(pick, key)))
                ax.plot([x], [y], "*", ms=16, color="tab:orange", markerfacecolor=face, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("seconds (PRT: bake once, relight in ms; Cycles: every lighting)")
        ax.set_ylabel("per-vertex error / mean radiance (%)")
        ax.set_title(f"{title}, shadows only, median over models x 8 HDRIs")
        ax.grid(True, which="both", alpha=0.3)
        low, high = ax.get_ylim()
        ax.set_ylim(low, high * 8)  # a band above the curves for the legend's two columns
        ax.legend(fontsize=7, ncol=2, loc="upper right")
    _plot_bounces(axes[1, 0], rows)
    _plot_sun(axes[1, 1], sh_only, windows, shadow_grid)
    fig.suptitle("PRT Bake: what accuracy costs in time (ground truth: Cycles diffuse bakes, 2048 samples)")
    fig.tight_layout()
    tmp = folder / "accuracy.tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, folder / "accuracy.png")
    plt.close(fig)


def _plot_bounces(ax, rows):
    """Per bounce-grid scene at its largest order and ray count, both ways (solid: bright
    lights exact); bounce 0 is the shadow grid's point for the same scene and setting."""
    bounced = [r for r in rows if r["method"] == LIGHTS and int(r["bounces"]) > 0]
    order = str(max(int(r["order"]) for r in bounced))
    rays = str(max(int(r["rays"]) for r in bounced))
    for scene in sorted({(r["model"], r["hdri"]) for r in bounced}):
        colour = None
        for method, style in ((LIGHTS, "o-"), (SH_ONLY, "o--")):
            pick = sorted((r for r in rows if r["method"] == method and
                           (r["model"], r["hdri"], r["order"], r["rays"]) == (*scene, order, rays)),
                          key=lambda r: int(r["bounces"]))
            xs, ys = _num(pick, "seconds"), 100 * _num(pick, "error_median")
            line, = ax.plot(xs, ys, style, color=colour, alpha=1.0 if method == LIGHTS else 0.5,
                            label=f"{scene[0]}, {scene[1]}" if method == LIGHTS else None)
            colour = line.get_color()
            for r, x, y in zip(pick, xs, ys, strict=True):
                ax.annotate(r["bounces"], (x, y), textcoords="offset points", xytext=(3, 3), fontsize=8, color=colour)
    ax.set_title(f"(c) bounces 0-3 (numbers), order {order}, {rays} rays; dashed: SH only")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("bake seconds")
    ax.set_ylabel("median error / mean radiance (%)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6)


def _plot_sun(ax, shadow_grid, windows, with_lights=()):
    """95th-percentile error by order: sun HDRIs with each window (the windows' own
    bakes) and with the bright lights extracted, and the other HDRIs at the same ray
    count for comparison."""
    rays = int(windows[0]["rays"]) if windows else max(int(r["rays"]) for r in shadow_grid)
    sun = [r for r in with_lights if int(r["rays"]) == rays and r["hdri"] in SUN_HDRIS]
    if sun:
        curve = _curve(sun, "order")
        ax.plot(list(curve), [100 * v[2] for v in curve.values()], "o-", color="tab:orange", lw=2,
                label="sun HDRIs, bright lights extracted")
    other = [r for r in shadow_grid if int(r["rays"]) == rays and r["hdri"] not in SUN_HDRIS]
    if other:
        curve = _curve(other, "order")
        ax.plot(list(curve), [100 * v[2] for v in curve.values()], "k:", marker="o",
                label="other HDRIs, no window")
    for window in sorted({r["window"] for r in windows}, key=lambda w: (w != "NONE", w)):
        pick = [r for r in windows if r["window"] == window]
        orders = sorted({int(r["order"]) for r in pick})
        ax.plot(orders, [100 * float(np.median([float(r["error_p95"]) for r in pick if int(r["order"]) == o]))
                         for o in orders], "o-" if window == "NONE" else "o--",
                color="k" if window == "NONE" else None,
                label="sun HDRIs, " + ("no window" if window == "NONE" else f"{window.lower()} window"))
    ax.set_title(f"(d) the sun problem ({rays} rays): hard shadows are not low-frequency")
    ax.set_yscale("log")
    ax.set_xlabel("SH order")
    ax.set_ylabel("95th-percentile error / mean radiance (%)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


# ----------------------------------------------------------------------- summary

def cycles_seconds_for(error, cycles_curve):
    """Seconds Cycles needs for ``error`` (median), log-log interpolated over its sample
    counts; None if even its most samples do not reach it."""
    pts = sorted(cycles_curve.values())  # by seconds
    secs = np.array([p[0] for p in pts])
    errs = np.array([p[1] for p in pts])
    if error >= errs[0]:
        return float(secs[0])
    if error < errs.min():
        return None
    for i in range(1, len(pts)):
        if errs[i] <= error:
            t = (math.log(error) - math.log(errs[i - 1])) / (math.log(errs[i]) - math.log(errs[i - 1]))
            return float(math.exp(math.log(secs[i - 1]) + t * (math.log(secs[i]) - math.log(secs[i - 1]))))
    return None


def summary(folder: pathlib.Path, seconds: float, run: dict | None = None, kept_cycles: str = ""):
    """``run``: the provenance the page names (``provenance.record()`` as the report began,
    before it wrote its files; now by default); ``kept_cycles``: where the Cycles rows
    were taken from, when they were not rendered again ('' when they were)."""
    rows = _read(folder / "accuracy.csv")
    auto = _read(folder / "accuracy_auto.csv")
    windows = _read(folder / "accuracy_windows.csv")
    shadow_grid, cycles = _split(rows)
    sh_only, _ = _split(rows, SH_ONLY)
    cycles_curve = _curve(cycles, "rays") if cycles else {}
    import provenance
    run = run or provenance.record()
    lines = ["# What accuracy costs in time", "",
             "![accuracy](accuracy.png)", "",
             f"Regenerated by `tests/bench/accuracy.py report` in {seconds / 60:.0f} min (commit {run['commit']}, "
             f"{run['date']}, Blender {run['blender']}, {run['cpu']}, {run['cores']} cores; references stored in "
             "`tests/bench/references/`, rendered once by `accuracy.py references`). Error: per-vertex "
             "|PRT - Cycles| over the mean radiance, against Cycles diffuse bakes at 2048 samples; each figure "
             "below is the median over every model and HDRI. PRT relights each bake twice: with the HDRI's "
             "compact bright lights taken out of the SH and lit exactly with their shadows (the default, "
             "`light_extraction` AUTO), and with everything in the SH."
             + (f" The Cycles rows (Cycles itself at 16 to 1024 samples) were not rendered again: they are "
                f"{kept_cycles}'s, which depend on Blender and the references alone." if kept_cycles else ""), ""]
    lines += ["| order | rays | bake s | relight ms | median error | p95 error | SH only: median | SH only: p95 "
              "| Cycles s for PRT's median on its scenes |",
              "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for order, rays in _recommended(shadow_grid):
        pick = [r for r in shadow_grid if int(r["order"]) == order and int(r["rays"]) == rays]
        plain = [r for r in sh_only if int(r["order"]) == order and int(r["rays"]) == rays]
        med, p95 = float(np.median(_num(pick, "error_median"))), float(np.median(_num(pick, "error_p95")))
        plain_med, plain_p95 = float(np.median(_num(plain, "error_median"))), float(np.median(_num(plain, "error_p95")))
        secs = float(np.median(_num(pick, "seconds")))
        relight = float(np.median(_num(pick, "relight_ms")))
        need = cycles_seconds_for(_median_on(pick, cycles), cycles_curve) if cycles_curve else None
        fewest = min(cycles_curve) if cycles_curve else None
        if not cycles_curve:
            need_text = "not measured"
        elif need is None:
            need_text = f"more than its {max(cycles_curve)} samples"
        elif _median_on(pick, cycles) >= cycles_curve[fewest][1]:
            need_text = f"<= {need:.1f} ({fewest} samples do better)"
        else:
            need_text = f"{need:.1f}"
        lines.append(f"| {order} | {rays} | {secs:.2f} | {relight:.1f} | {100 * med:.2f} % | {100 * p95:.2f} % | "
                     f"{100 * plain_med:.2f} % | {100 * plain_p95:.2f} % | {need_text} |")
    for method, what in ((LIGHTS, "with the bright lights extracted"), (SH_ONLY, "everything in the SH")):
        pick = [r for r in auto if r["method"] == method]
        if pick:
            chosen = sorted({r["chosen"] for r in pick})
            lines += ["", f"AUTO at the defaults (order 5, 256 rays), {what}, chose {', '.join(chosen)}: median "
                          f"error {100 * float(np.median(_num(pick, 'error_median'))):.2f} %, p95 "
                          f"{100 * float(np.median(_num(pick, 'error_p95'))):.2f} %, in "
                          f"{float(np.median(_num(pick, 'seconds'))):.2f} s (the "
                          f"{'filled' if method == LIGHTS else 'hollow'} star on the plot)."]
    lines += ["", _speed_sentence(shadow_grid, cycles, cycles_curve), "", _orders_sentence(shadow_grid, sh_only), "",
              _aims_sentence(rows), "",
              _bounce_sentence(rows), "", _sun_sentence(sh_only, windows, shadow_grid), ""]
    tmp = folder / "accuracy.tmp.md"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, folder / "accuracy.md")


def _aims_sentence(rows, order=6, rays=1024):
    """The figures the accuracy aims name, at order 6 and 1,024 rays, shadows only, both ways: the medians
    over the scenes of each scene's median and p95, the worst HDRI's p95 (median over the
    models) and the sun HDRIs'."""
    def stats(method):
        pick = [r for r in rows if r["method"] == method and int(r["bounces"]) == 0 and int(r["order"]) == order
                and int(r["rays"]) == rays]
        if not pick:
            return None
        by_hdri = {h: float(np.median([float(r["error_p95"]) for r in pick if r["hdri"] == h]))
                   for h in sorted({r["hdri"] for r in pick})}
        worst = max(by_hdri, key=by_hdri.get)
        return (float(np.median(_num(pick, "error_median"))), float(np.median(_num(pick, "error_p95"))), worst,
                by_hdri[worst], {h: by_hdri[h] for h in SUN_HDRIS if h in by_hdri}, len(pick))

    lights, plain = stats(LIGHTS), stats(SH_ONLY)
    if lights is None or plain is None:
        return ""
    sun = ", ".join(f"{h} {100 * v:.1f} %" for h, v in lights[4].items())
    return (f"Order {order}, {rays} rays, shadows, over the {lights[5]} scenes, with the bright lights extracted "
            f"(everything in the SH): median error {100 * lights[0]:.2f} % ({100 * plain[0]:.2f} %), "
            f"95th percentile {100 * lights[1]:.2f} % ({100 * plain[1]:.2f} %); the worst HDRI's p95 (median over "
            f"the models) {lights[2]} {100 * lights[3]:.1f} % ({plain[2]} {100 * plain[3]:.1f} %); the sun HDRIs' "
            f"p95: {sun}.")


def _orders_sentence(shadow_grid, sh_only, rays=2048):
    """By order at ``rays`` (the grid's most, where the rays' noise is least): the median
    over the scenes of each scene's p95, with the bright lights extracted and with
    everything in the SH, and the medians over the models of the bake's seconds and the
    relight's milliseconds."""
    if not any(int(r["rays"]) == rays for r in shadow_grid):
        rays = max(int(r["rays"]) for r in shadow_grid)
    parts = []
    for order in sorted({int(r["order"]) for r in shadow_grid}):
        pick = [r for r in shadow_grid if int(r["order"]) == order and int(r["rays"]) == rays]
        plain = [r for r in sh_only if int(r["order"]) == order and int(r["rays"]) == rays]
        parts.append(f"{order}: {100 * float(np.median(_num(pick, 'error_p95'))):.2f} % "
                     f"(SH only {100 * float(np.median(_num(plain, 'error_p95'))):.2f} %; bake "
                     f"{float(np.median(_num(pick, 'seconds'))):.2f} s, relight "
                     f"{float(np.median(_num(pick, 'relight_ms'))):.1f} ms)")
    scenes = len({(r["model"], r["hdri"]) for r in shadow_grid})
    return (f"By order at {rays:,} rays, with the bright lights extracted, the 95th-percentile error (median over "
            f"the {scenes} scenes; SH only in brackets) and the bake's seconds and the relight's milliseconds "
            "(medians over the models, of at most about 8,000 vertices): " + "; ".join(parts) + ".")


def _recommended(shadow_grid):
    """The (order, rays) points worth naming: the cheapest per order whose median error
    is within 10 % of that order's best (more rays buy nothing past it)."""
    out = []
    for order in sorted({int(r["order"]) for r in shadow_grid}):
        curve = _curve([r for r in shadow_grid if int(r["order"]) == order], "rays")
        best = min(v[1] for v in curve.values())
        out.append((order, min(r for r, v in curve.items() if v[1] <= 1.1 * best)))
    return out


def _median_on(prt_rows, cycles):
    """PRT's median error over the scenes Cycles' sweep covers (the fair comparison)."""
    scenes = {(r["model"], r["hdri"]) for r in cycles}
    return float(np.median([float(r["error_median"]) for r in prt_rows if (r["model"], r["hdri"]) in scenes]))


def _speed_sentence(shadow_grid, cycles, cycles_curve):
    """What the curves say, at the default order 5 and 256 rays (or the nearest point)."""
    order = 5 if any(int(r["order"]) == 5 for r in shadow_grid) else max(int(r["order"]) for r in shadow_grid)
    rays = 256 if any(int(r["rays"]) == 256 for r in shadow_grid) else max(int(r["rays"]) for r in shadow_grid)
    pick = [r for r in shadow_grid if int(r["order"]) == order and int(r["rays"]) == rays]
    med = float(np.median(_num(pick, "error_median")))
    secs = float(np.median(_num(pick, "seconds")))
    relight = float(np.median(_num(pick, "relight_ms")))
    text = (f"What the plot says: error falls with the order much more than with the rays (past a few hundred "
            f"rays the truncation of the SH dominates). With shadows at order {order} and {rays} rays (effects "
            f"SHADOWED; AUTO at the same settings, which first probes and measures what a bounce would add, takes "
            f"longer: its star) PRT bakes in {secs:.2f} s to a median error of {100 * med:.1f} %, once, and then "
            f"relights any rotation or HDRI in {relight:.1f} ms (medians over the models, of at most about 8,000 "
            "vertices)")
    need = cycles_seconds_for(_median_on(pick, cycles), cycles_curve) if cycles_curve else None
    if need is not None:
        text += (f"; a Cycles bake needs {need:.1f} s for the median error PRT reaches on the same scenes, and a new "
                 "bake for every lighting")
    return text + "."


def _bounce_sentence(rows):
    bounced = [r for r in rows if r["method"] == LIGHTS and int(r["bounces"]) > 0]
    if not bounced:
        return ""
    order = max(int(r["order"]) for r in bounced)
    rays = max(int(r["rays"]) for r in bounced)
    scenes = {(r["model"], r["hdri"]) for r in bounced}
    by = {}
    plain = {}
    for r in rows:
        if (r["method"] in (LIGHTS, SH_ONLY) and (r["model"], r["hdri"]) in scenes and int(r["order"]) == order
                and int(r["rays"]) == rays):
            (by if r["method"] == LIGHTS else plain).setdefault(int(r["bounces"]), []).append(r)
    parts = [f"{b}: {100 * float(np.median(_num(by[b], 'error_median'))):.1f} % "
             f"(SH only {100 * float(np.median(_num(plain[b], 'error_median'))):.1f} %) in "
             f"{float(np.median(_num(by[b], 'seconds'))):.2f} s" for b in sorted(by)]
    return (f"Bounces, against references with as many diffuse bounces (order {order}, {rays} rays, median over "
            f"{len(scenes)} scenes, bright lights extracted): " + "; ".join(parts) + ". Each bounce's reference "
            "is another scene, so the error stays at the level the order allows while the light it adds is "
            "captured; an extracted sun's bounced light goes through the bounce part of the transfer, evaluated "
            "at the sun's direction.")


def _sun_sentence(shadow_grid, windows, with_lights=()):
    if not windows:
        return ""
    top = max(int(r["order"]) for r in windows)
    rays = int(windows[0]["rays"])

    def p95(rows):
        return 100 * float(np.median([float(r["error_p95"]) for r in rows]))

    sun = [r for r in windows if r["window"] == "NONE" and int(r["order"]) == top]
    other = [r for r in shadow_grid if r["hdri"] not in SUN_HDRIS and int(r["order"]) == top and
             int(r["rays"]) == rays]
    text = (f"The sun problem: at order {top} and {rays} rays the 95th-percentile error is {p95(sun):.1f} % under "
            f"the sun HDRIs ({', '.join(SUN_HDRIS)}) against {p95(other):.1f} % under the others: a small sun's hard "
            "shadow is not low-frequency, and more bands converge slowly.")
    parts = [f"{w.lower()} {p95([r for r in windows if r['window'] == w and int(r['order']) == top]):.1f} %"
             for w in sorted({r["window"] for r in windows} - {"NONE"})]
    if parts:
        text += " The ringing windows, same order, 95th percentile: " + ", ".join(parts) + "."
    extracted = [r for r in with_lights if r["hdri"] in SUN_HDRIS and int(r["order"]) == top and int(r["rays"]) == rays]
    if extracted:
        text += (f" Taking the bright lights out of the SH and lighting them exactly, with their shadows, solves it: "
                 f"{p95(extracted):.1f} % at the same order.")
    return text
