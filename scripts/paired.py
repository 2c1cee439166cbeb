#!/usr/bin/env python3
"""Paired bootstrap 95 % intervals of mode B against mode A on the same
walks of a closed-loop run (its walks.csv): contacts per trip, time to the
goal (walks both arrived on), cue changes per minute and arrivals. The
closed-loop report gives the contacts' intervals itself; this adds the
others (issue 25: the goal-aware CXA against the planner alone).

    scripts/paired.py RUN/walks.csv MODE_A MODE_B [RUN2/walks.csv ...]
"""
import csv, random, sys

def walks(paths, mode):
    out = {}
    for p in paths:
        for r in csv.DictReader(open(p)):
            if r["guidance"] == mode:
                out[(p, r["scene"], r["seed"])] = r
    return out

def main():
    files = [sys.argv[1]] + sys.argv[4:]
    a_mode, b_mode = sys.argv[2], sys.argv[3]
    a, b = walks(files, a_mode), walks(files, b_mode)
    keys = sorted(set(a) & set(b))
    if not keys:
        sys.exit(f"paired.py: no walk has both {a_mode} and {b_mode}")
    f = lambda r, k: float(r[k])
    pairs = [(a[k], b[k]) for k in keys]
    def stats(sample):
        s = {}
        ca = sum(f(x, "collisions") for x, _ in sample); cb = sum(f(y, "collisions") for _, y in sample)
        s["contacts per trip"] = cb / ca if ca else float("nan")
        both = [(x, y) for x, y in sample if x["arrived"] == "true" and y["arrived"] == "true"]
        ta = sum(f(x, "time_s") for x, _ in both); tb = sum(f(y, "time_s") for _, y in both)
        s["time to goal (both arrived)"] = tb / ta if ta else float("nan")
        ra = sum(f(x, "cue_changes") for x, _ in sample) / sum(f(x, "time_s") for x, _ in sample)
        rb = sum(f(y, "cue_changes") for _, y in sample) / sum(f(y, "time_s") for _, y in sample)
        s["cue changes per minute"] = rb / ra if ra else float("nan")
        aa = sum(x["arrived"] == "true" for x, _ in sample); ab = sum(y["arrived"] == "true" for _, y in sample)
        s["arrivals"] = ab / aa if aa else float("nan")
        return s, (ca, cb, ta / max(len(both), 1), tb / max(len(both), 1), 60 * ra, 60 * rb, aa, ab, len(both))
    point, raw = stats(pairs)
    rng = random.Random(1)
    boots = {k: [] for k in point}
    for _ in range(2000):
        s, _ = stats([pairs[rng.randrange(len(pairs))] for _ in pairs])
        for k, v in s.items():
            boots[k].append(v)
    ca, cb, ta, tb, ra, rb, aa, ab, nb = raw
    print(f"{len(pairs)} paired walks; {b_mode} against {a_mode}\n")
    print(f"| measure | {a_mode} | {b_mode} | ratio (95 % interval) |\n|---|---|---|---|")
    vals = {"contacts per trip": (ca / len(pairs), cb / len(pairs)),
            "time to goal (both arrived)": (ta, tb),
            "cue changes per minute": (ra, rb),
            "arrivals": (aa, ab)}
    for k, v in point.items():
        bs = sorted(x for x in boots[k] if x == x)
        lo, hi = bs[int(0.025 * len(bs))], bs[int(0.975 * len(bs)) - 1]
        unit = " s" if k.startswith("time") else ""
        va, vb = vals[k]
        fa = f"{va:.3f}{unit}" if isinstance(va, float) else str(va)
        fb = f"{vb:.3f}{unit}" if isinstance(vb, float) else str(vb)
        print(f"| {k} | {fa} | {fb} | {v:.3f} ({lo:.3f}–{hi:.3f}) |")
    print(f"\n(time to goal over the {nb} walks both arrived on)")

main()
