"""The command line's text: the tables and lines it prints, from plain data."""

from pathlib import Path

MISSING = "—"

#: The scorecard's columns: (summary metric, header, unit, format).
SCORECARD_COLUMNS = [("contour_error_mean_px", "contour", "px", ".3f"),
                     ("corner_rms_mean_px", "corner RMS", "px", ".3f"),
                     ("precision_at_2px", "P@2", "%", ".1%"),
                     ("failures_per_100_frames", "failures", "/100 frames", ".2f"),
                     ("time_median_ms", "median step", "ms", ".2f")]


def summary_lines(summary):
    """A dataset summary as aligned ``key  value`` lines (floats to 3 decimals)."""
    width = max(len(k) for k in summary)
    return "\n".join(f"  {k:<{width}}  {f'{v:.3f}' if isinstance(v, float) else v}"
                     for k, v in summary.items())


def _cell(v, fmt):
    if v is None or (isinstance(v, float) and v != v):
        return MISSING
    return format(v, fmt).replace("%", "") if fmt.endswith("%") else format(v, fmt)


def scorecard_table(card):
    """The scorecard as aligned columns with units; "—" where a metric has no value."""
    rows = [(Path(r["path"]).parent.name, r["tracker"], r["summary"]) for r in card["runs"]]
    rows += [("(pooled)", name, s) for name, s in card["pooled"].items()]
    table = [[d, t, *(_cell(s.get(k), f) for k, _, _, f in SCORECARD_COLUMNS)]
             for d, t, s in rows]
    heads = ["dataset", "tracker", *(h for _, h, _, _ in SCORECARD_COLUMNS)]
    units = ["", "", *(f"({u})" for _, _, u, _ in SCORECARD_COLUMNS)]
    widths = [max(len(x) for x in col) for col in zip(heads, units, *table, strict=True)]

    def line(cells):
        return "  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()
    return "\n".join(line(r) for r in [heads, units, *table])


def image_runs_table(rows):
    """A recording's runs, ``rows`` of ``(tracker name, lost summary)``: frames, frames
    reported lost, the longest lost spell, the median step time (and corner RMS)."""
    corners = any(s["corner_rms_mean_px"] is not None for _, s in rows)
    width = max(10, *(len(name) + 2 for name, _ in rows))
    out = [f"{'tracker':<{width}}{'frames':>8}{'lost':>8}{'longest lost':>14}"
           f"{'median step':>13}" + (f"{'corner RMS':>12}" if corners else ""),
           f"{'':<{width}}{'':>8}{'(frames)':>8}{'(frames)':>14}{'(ms)':>13}"
           + (f"{'(px)':>12}" if corners else "")]
    for name, s in rows:
        step = MISSING if s["median_step_ms"] is None else f"{s['median_step_ms']:.2f}"
        corner = "" if not corners else MISSING.rjust(12) if s["corner_rms_mean_px"] is None \
            else f"{s['corner_rms_mean_px']:12.3f}"
        out.append(f"{name:<{width}}{s['frames']:>8}{s['frames_lost']:>8}"
                   f"{s['longest_lost_spell']:>14}{step:>13}{corner}")
    return "\n".join(out)


def servo_line(spec, result, summary, out):
    """One servo run: law, outcome, final errors, path ratio, border margin, folder."""
    def fmt(v, f):
        return MISSING if v is None else format(v, f)
    when = (f"converged at step {summary['steps_to_converge']} ({result.steps} steps run)"
            if summary.get("steps_to_converge") is not None
            else f"{result.stop_reason} after {result.steps} steps")
    return (f"{spec.name}: {spec.law}, {when} "
            f"(final error {fmt(summary['final_position_error_mm'], '.3g')} mm, "
            f"{fmt(summary['final_orientation_error_deg'], '.3g')} deg; path ratio "
            f"{fmt(summary['path_length_ratio'], '.3f')}; min border margin "
            f"{fmt(summary['min_border_margin_px'], '.1f')} px) -> {out}")


def servo_catalogue_text():
    """The laws, robots, sources, noise models and servo scenarios, from plain data (no
    numerics imported: it answers at once)."""
    from vsreplay.servo.catalogue import (
        LAW_INFO,
        NOISE_MODELS,
        ROBOTS,
        SOURCES,
        list_servo_scenarios,
    )

    out = ["laws:"]
    out += [f"  {name:<12} needs {needs:<7} {desc} [{ref}]"
            for name, (needs, desc, ref, _, _) in sorted(LAW_INFO.items())]
    out += ["robots:", f"  {'free':<12} a free-flying camera (the screw applied exactly on "
            f"SE(3))"]
    out += [f"  {name:<12} {desc}" for name, desc in ROBOTS.items()]
    out += ["  FILE.urdf    your own robot", "sources:"]
    out += [f"  {name:<20} {desc}" for name, desc in SOURCES.items()]
    out += ["noise models:"] + [f"  {name:<12} {desc}" for name, desc in NOISE_MODELS.items()]
    out += ["servo scenarios:"]
    out += [f"  {name:<24} {desc}" for name, desc, _ in list_servo_scenarios()]
    return "\n".join(out)


def trackers_text(entries, outputs):
    """Every registered tracker: name, capabilities, origin and description."""
    width = max(len(e.name) for e in entries)
    out = []
    for e in entries:
        out.append(f"{e.name:<{width}}  {e.capabilities.summary():<32}  {e.origin}")
        if e.description:
            out.append(f"{'':<{width}}  {e.description}")
    out.append("\noutputs: " + "; ".join(f"{k}: {v}" for k, v in outputs.items()))
    out.append("also: package.module:Factory (a Python factory), trax:NAME (a trackers "
               "file's), any with options NAME?key=value&key=value (see docs/trackers.md)")
    return "\n".join(out)


def sweep_plan_text(name, plan):
    """The sweep's size and estimated cost before reuse."""
    return (f"sweep {name}: {plan['sequences']} sequences ({plan['frames']} frames), "
            f"{plan['render_units']} render, {plan['score_units']} score and "
            f"{plan['servo_units']} servo units"
            + (f", {plan['domain_units']} domain units ({plan['trials']} servo trials, "
               f"about {plan.get('estimated_servo_s', 0) / 60:.1f} min)"
               if plan.get("domain_units") else "") + "; estimated "
            f"{plan['estimated_render_s'] / 60:.1f} min of rendering and "
            f"{plan['estimated_track_s'] / 60:.1f} min of tracking (one core's time; divide "
            f"by the workers), before reuse")


def sweep_jobs_text(jobs):
    """One line per sequence of a dry run: render key, seed, labels, what runs on it (a
    sampled sweep's units, jobs of their own, counted on their sequence's line)."""
    lines, seen = [], {}
    for j in jobs:
        seen.setdefault(j["render_key"], []).append(j)
    for key, group in seen.items():
        j = group[0]
        trials = {}
        for g in group:
            for law, n in _trials_per_law(g).items():
                trials[law] = trials.get(law, 0) + n
        what = [*j["trackers"], *(s["law"] for s in j["servo"]),
                *(f"{n} trials of {law}" for law, n in trials.items())]
        lines.append(f"  {key}  seed {j['seed']}  "
                     f"{', '.join(f'{k}={v}' for k, v in j['labels'].items())}  -> "
                     f"{', '.join(what)}")
    return "\n".join(lines)


def _trials_per_law(job):
    out = {}
    for u in job.get("domain", []):
        out[u["condition"]] = out.get(u["condition"], 0) + len(u["trials"])
    return out


def domain_text(stats):
    """Per law of a sampled sweep: converged of counted trials, the rate's interval, the
    failing outcomes that occurred."""
    lines = []
    for law, d in stats["laws"].items():
        s = d["success"]
        rate = "n/a" if s["rate"] is None else \
            f"{100 * s['rate']:.0f} % [{100 * s['low']:.0f}, {100 * s['high']:.0f}]"
        other = ", ".join(f"{o} {n}" for o, n in d["outcomes"].items()
                          if n and o != "converged")
        lines.append(f"  {law}: {s['successes']} of {s['n']} converged, {rate} "
                     f"({100 * stats['level']:.0f} % Clopper-Pearson)"
                     + (f"; {other}" if other else ""))
    return "\n".join(lines)


def sweep_done_text(name, doc, out):
    """Computed, reused and failed units, the recomputed ones and the first failures."""
    c = doc["counts"]
    lines = [f"sweep {name}: {c.get('computed', 0)} computed, {c.get('reused', 0)} reused, "
             f"{c.get('failed', 0)} failed units in {doc['wall_time_s']:.1f} s -> {out}"]
    if c.get("recomputed"):
        n = c["recomputed"]
        lines.append(f"  recomputed {n} unit{'s' if n != 1 else ''} whose files changed:")
        lines += [f"    {r['unit']} {r['sequence']} {r['tracker']}: {r['message']}"
                  for r in doc.get("recomputed", [])[:5]]
    lines += [f"  failed: {f['sequence']} {f['unit']} {f['tracker']}: {f['message']}"
              for f in doc["failures"][:5]]
    if doc.get("domain_statistics"):
        lines.append(domain_text(doc["domain_statistics"]))
    return "\n".join(lines)


def workers_text(workers, have_folder):
    """The workers a scheduler sees and whether each can run the sweep (before the sweep
    folder exists, its absence on a worker is not yet a problem)."""
    lines = [f"the scheduler sees {len(workers)} worker{'s' if len(workers) != 1 else ''}:"]
    for name, addr, problem in workers:
        if not have_folder and problem and problem.startswith("does not see"):
            problem = None  # (no sweep folder yet: the run checks it)
        lines.append(f"  {name}  {addr}  {problem or 'ready'}")
    return "\n".join(lines)


def verify_text(name, results):
    """``sweep --verify``'s verdict per unit; ``results`` of ``(kind, key, problem)``."""
    bad = [(kind, key, p) for kind, key, p in results if p is not None]
    lines = [f"sweep {name}: {len(results) - len(bad)} of {len(results)} units as they were "
             f"written"]
    lines += [f"  {kind} {key}: {problem}" for kind, key, problem in bad]
    return "\n".join(lines)
