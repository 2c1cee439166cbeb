#!/usr/bin/env python3
"""False alarms on real walks (issue 24): replays every recording of a folder
through `egonav replay` with a profile and sums, per scene (the file name up
to its first '-'), the STOPs and the time in STOP from each run's summary.
Nobody in the real-motion recordings collides, so every STOP there is a
false alarm as far as contact goes.

    egonav-train eth-ucy --data DATA/eth_ucy --out DIR --recordings 12 --recordings-only
    scripts/false-alarms.py DIR/recordings [PROFILE.toml]
"""
import collections, glob, os, re, subprocess, sys

folder = sys.argv[1]
profile = sys.argv[2] if len(sys.argv) > 2 else "firmware-config/default.toml"
egonav = os.environ.get("EGONAV", "target/release/egonav")
line = re.compile(r"\s+(\w+)\s+entered\s+(\d+)×\s+([\d.]+) s")
agg = collections.defaultdict(lambda: [0, 0.0, 0.0, 0])
for rec in sorted(glob.glob(os.path.join(folder, "*.egr"))):
    run = subprocess.run([egonav, "replay", rec, "--config", profile],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if run.returncode != 0:
        sys.exit(f"{rec}: egonav replay exited {run.returncode}")
    a = agg[os.path.basename(rec).split("-")[0]]
    for m in map(line.match, run.stderr.splitlines()):
        if m:
            a[2] += float(m.group(3))
            if m.group(1) == "STOP":
                a[0] += int(m.group(2))
                a[1] += float(m.group(3))
    a[3] += 1
print(f"profile {profile}")
print("| scene | walks | minutes | STOPs | STOPs/min | time in STOP |")
print("|---|---|---|---|---|---|")
for scene, (n, stop_s, dur_s, walks) in sorted(agg.items()):
    minutes = dur_s / 60
    print(f"| {scene} | {walks} | {minutes:.1f} | {n} | {n / minutes:.2f} | {100 * stop_s / dur_s:.1f} % |")
