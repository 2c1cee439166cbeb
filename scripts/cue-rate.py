#!/usr/bin/env python3
"""Cues per minute on recordings (issue 27, the cue-rate budget): replays
each recording through `egonav replay` with a profile and counts, from the
cue log, the cue events, the direction changes (ON, BEAR, TURN, BACK to
another of them, or to its other side) and the STOPs and FAILs, and, from
the summary, the speech callouts other than the alarms ("stop", "guidance
paused", "guidance resumed"); per minute of recording (`egonav inspect`).

    scripts/cue-rate.py PROFILE.toml [RECORDING.egr ...]   # default: sim-inputs/*.egr
"""
import glob, os, re, subprocess, sys

profile = sys.argv[1]
recs = sys.argv[2:] or sorted(glob.glob("sim-inputs/*.egr"))
egonav = os.environ.get("EGONAV", "target/release/egonav")
DIRECTIONAL = {"ON", "BEAR", "TURN", "BACK"}
ALARMS = {"stop", "guidance paused", "guidance resumed"}
state = re.compile(r'"state":"(\w+)","bearing_deg":([-\d.]+|null)')
tot = [0.0, 0, 0, 0, 0]
print(f"profile {profile}")
print("| recording | minutes | cue events/min | direction changes/min | STOP+FAIL/min | callouts/min |")
print("|---|---|---|---|---|---|")
for rec in recs:
    ins = subprocess.run([egonav, "inspect", rec, "--config", profile],
                         capture_output=True, text=True, check=True).stdout
    minutes = float(re.search(r"duration ([\d.]+) s", ins).group(1)) / 60
    run = subprocess.run([egonav, "replay", rec, "--config", profile],
                         capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{rec}: egonav replay exited {run.returncode}")
    events = changes = alarms = 0
    prev = None
    for m in map(state.search, run.stdout.splitlines()):
        if not m:
            continue
        s, b = m.group(1), m.group(2)
        side = None if b == "null" else float(b) < 0
        events += 1
        alarms += s in ("STOP", "FAIL")
        if prev and s in DIRECTIONAL and prev[0] in DIRECTIONAL:
            changes += 1
        prev = (s, side)
    line = next((l for l in run.stderr.splitlines() if l.startswith("speech (")), "")
    said = sum(p not in ALARMS for p in re.findall(r'"([^"]+)"', line))
    for i, v in enumerate((minutes, events, changes, alarms, said)):
        tot[i] += v
    print(f"| {os.path.basename(rec)} | {minutes:.2f} | {events / minutes:.1f} | "
          f"{changes / minutes:.1f} | {alarms / minutes:.1f} | {said / minutes:.1f} |")
m = tot[0]
print(f"| all | {m:.2f} | {tot[1] / m:.1f} | {tot[2] / m:.1f} | {tot[3] / m:.1f} | {tot[4] / m:.1f} |")
