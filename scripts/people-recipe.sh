#!/bin/bash
# The people forecaster's recipe (issue 25, docs/people-forecaster.md): one
# run per leave-one-scene-out fold (eth, hotel, zara1, zara2, trajnet) and
# the shipped model (every recording), then the offline table against
# constant velocity, each fold on its own held-out scene, clean and noisy.
# Resumable: a run whose model-int8.egm exists is skipped (a run takes a
# minute or two, so a stopped one starts again).
#
#   scripts/people-recipe.sh [OUT]       # default: people-recipe/
#   BIN=path/to/egonav-train SHARED=../shared/data scripts/people-recipe.sh OUT
#
# With the runtime's own tracks (docs/closed-loop.md, "Learned forecasts of
# the people around"): HARVEST=DIR first runs the closed loop's harvest into
# DIR/{eth_ucy,trajnet,social} (seeds 30-33, skipped where present) and
# trains on it too, 12 epochs:
#   HARVEST=harvest PEOPLE_EPOCHS=12 scripts/people-recipe.sh OUT
set -euo pipefail
BIN=${BIN:-target/release/egonav-train}
SHARED=$(realpath "${SHARED:-../shared/data}")
OUT=${1:-people-recipe}
mkdir -p "$OUT"
OUT=$(realpath "$OUT")

# Chosen on the folds' validation parts (docs/people-forecaster.md).
OPTS=${PEOPLE_OPTS:---hidden 128,128 --epochs ${PEOPLE_EPOCHS:-40} --lr 2e-3 --lr-final 1e-4 --noise 0.5 --mirror --seed 1 --select}

if [ -n "${HARVEST:-}" ]; then
    mkdir -p "$HARVEST"
    HARVEST=$(realpath "$HARVEST")
    for c in eth_ucy trajnet social; do
        [ -d "$HARVEST/$c" ] && continue
        # A harvest stopped part-way starts again (its cached walks would write no samples).
        rm -rf "$HARVEST/$c.part" "$HARVEST/walks-$c"
        crowd=()
        [ "$c" != social ] && crowd=(--crowd replay --crowd-data "$SHARED/$c")
        "$BIN" closed-loop --walks 100 --seed 30,31,32,33 --modes runtime-planner "${crowd[@]}" \
            --people-harvest "$HARVEST/$c.part" --out "$HARVEST/walks-$c"
        mv "$HARVEST/$c.part" "$HARVEST/$c"
    done
    OPTS="$OPTS --harvest $HARVEST/eth_ucy --harvest $HARVEST/trajnet --harvest $HARVEST/social"
fi

for f in eth hotel zara1 zara2 trajnet none; do
    run="$OUT/fold-$f"
    [ "$f" = none ] && run="$OUT/ship"
    [ -f "$run/model-int8.egm" ] && continue
    # shellcheck disable=SC2086
    "$BIN" people-train --eth-ucy "$SHARED/eth_ucy" --trajnet "$SHARED/trajnet" \
        --holdout "$f" --run "$run" $OPTS 2>&1 | tee "$OUT/train-$f.log"
done

{
    echo "# people-recipe: $(git rev-parse --short HEAD 2>/dev/null || echo unknown), $(lscpu | grep 'Model name' | sed 's/  */ /g')"
    echo "# $BIN people-eval --eth-ucy DATA/eth_ucy --trajnet DATA/trajnet --model $OUT --noise {0,1}"
    echo
    "$BIN" people-eval --eth-ucy "$SHARED/eth_ucy" --trajnet "$SHARED/trajnet" --model "$OUT" --noise 0
    echo
    "$BIN" people-eval --eth-ucy "$SHARED/eth_ucy" --trajnet "$SHARED/trajnet" --model "$OUT" --noise 1
} > "$OUT/eval.txt"
cat "$OUT/eval.txt"
