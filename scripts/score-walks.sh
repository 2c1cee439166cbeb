#!/bin/bash
# Replays real-motion walks (egonav-train eth-ucy --recordings N) through the
# whole runtime with a given model and reports, per scene and over all walks,
# the prediction-weighted ADE of the path used (with arbitration), of the
# model alone and of constant velocity (egonav replay --score-json).
#
#   scripts/score-walks.sh MODEL.egm WALK.egr... [> table.md]
#   EGONAV=target/release/egonav CONFIG=firmware-config/default.toml
set -euo pipefail
EGONAV=${EGONAV:-target/release/egonav}
CONFIG=${CONFIG:-firmware-config/default.toml}
model=$(realpath "$1"); shift
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
sed "s#^path = .*egm\"#path = \"$model\"#" "$CONFIG" > "$tmp/profile.toml"
grep -q "$model" "$tmp/profile.toml" || { echo "score-walks: no [model] path in $CONFIG" >&2; exit 2; }
for w in "$@"; do
    "$EGONAV" replay "$w" --config "$tmp/profile.toml" --score-json "$tmp/$(basename "$w" .egr).json" > /dev/null 2> "$tmp/err" ||
        { echo "score-walks: $w: $(tail -1 "$tmp/err")" >&2; exit 1; }
done
python3 - "$tmp" <<'P'
import json, os, sys, collections
d = sys.argv[1]
by = collections.defaultdict(lambda: [0, 0.0, 0.0, 0.0, 0])
for f in sorted(os.listdir(d)):
    if not f.endswith(".json"): continue
    j = json.load(open(os.path.join(d, f)))
    n = j["predictions"]
    for key in (f.split("-")[0], "all walks"):
        b = by[key]
        b[0] += n; b[1] += n * j["used"]["ade_m"]; b[2] += n * j["model"]["ade_m"]; b[3] += n * j["constant_velocity"]["ade_m"]; b[4] += 1
print("| scene | walks | predictions | constant velocity ADE m | model alone ADE m | used ADE m |")
print("|---|---|---|---|---|---|")
for k in sorted(by, key=lambda k: (k == "all walks", k)):
    n, u, m, c, w = by[k]
    print(f"| {k} | {w} | {n} | {c/n:.3f} | {m/n:.3f} ({100*(m/c-1):+.1f} %) | {u/n:.3f} ({100*(u/c-1):+.1f} %) |")
P
