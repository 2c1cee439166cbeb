#!/bin/bash
# The shipped model's recipe (issue 14, docs/results.md "Real pedestrians"):
# pretrain on the calibrated synthetic world, then fine-tune on real walkers
# (ETH/UCY + TrajNet), once per leave-one-scene-out fold and once on every
# ETH/UCY file for the shipped model. Resumable: data steps are skipped when
# their manifest exists, and run directories resume.
#
#   scripts/recipe.sh [OUT]          # default: recipe/
#   BIN=path/to/egonav-train SHARED=../shared/data scripts/recipe.sh
#
# With the LibTorch backend (docs/trainer-speed.md) it is ~4x faster:
#   eval "$(scripts/train-fast-setup.sh --env)"; cargo build --release --features train-tch
#   EGONAV_TRAIN_BACKEND=tch scripts/recipe.sh
set -euo pipefail
BIN=${BIN:-target/release/egonav-train}
SHARED=$(realpath "${SHARED:-../shared/data}")
OUT=${1:-recipe}
mkdir -p "$OUT"
OUT=$(realpath "$OUT")

ARCH="--modalities pose,semantics --d-model 64 --ff 128 --enc-layers 2 --dec-layers 2"
FINE="$ARCH --loss distance --mirror --epochs 4 --batch 256 --lr 3e-4 --lr-final 3e-5 --seed 1"

[ -f "$OUT/synth/manifest.toml" ] || "$BIN" gen --out "$OUT/synth" --seed 1 --jobs 2
# The synthetic validation set for the pretraining's --select: other walks
# of the same world (seed 2), never the test split.
[ -f "$OUT/synth/val/manifest.toml" ] ||
    "$BIN" gen --out "$OUT/synth/val" --seed 2 --train 2500 --test 0 --jobs 2
[ -f "$OUT/ethucy/eth/manifest.toml" ] ||
    "$BIN" eth-ucy --data "$SHARED/eth_ucy" --out "$OUT/ethucy" --scenes eth,hotel,zara1,zara2
[ -f "$OUT/trajnet/manifest.toml" ] || "$BIN" trajnet --data "$SHARED/trajnet" --out "$OUT/trajnet"

# Every ETH/UCY file as training data for the shipped model: the four test
# recordings whole, the other two recordings' train and val parts (links to
# the shared files, no copies).
if [ ! -f "$OUT/ethucy-all/all/manifest.toml" ]; then
    src="$OUT/ethucy-all-src"
    mkdir -p "$src/all/train" "$src/all/val"
    ln -sfn "$SHARED/eth_ucy/maps" "$src/maps"
    for s in eth hotel zara1 zara2; do
        for f in "$SHARED/eth_ucy/$s/test/"*.txt; do ln -sf "$f" "$src/all/train/"; done
    done
    for f in "$SHARED/eth_ucy/eth/train/"{crowds_zara03,uni_examples}*.txt; do ln -sf "$f" "$src/all/train/"; done
    for f in "$SHARED/eth_ucy/eth/val/"{crowds_zara03,uni_examples}*.txt; do ln -sf "$f" "$src/all/val/"; done
    "$BIN" eth-ucy --data "$src" --out "$OUT/ethucy-all" --scenes all
fi

# The recipe's three steps, each a resumable run in RUNS/: `pretrain RUNS
# ARCH`, `folds RUNS FINE [options]` (one per held-out scene, from
# RUNS/pretrain) and `ship_run RUNS FINE` (every ETH/UCY file).
pretrain() {
    "$BIN" train --data "$OUT/synth" --run "$1/pretrain" $2 \
        --epochs ${PRE_EPOCHS:-40} --batch 256 --lr 1e-3 --lr-final 1e-4 --seed 1 --select
}
folds() {
    local init=$1/pretrain/model.egm runs=$1 fine=$2
    shift 2
    [ "${1:-}" = --into ] && { runs=$2; shift 2; }
    for f in eth hotel zara1 zara2; do
        "$BIN" train --data "$OUT/ethucy/$f" --data "$OUT/trajnet" --run "$runs/fold-$f" \
            --init "$init" $fine "$@" --select
    done
}
ship_run() {
    "$BIN" train --data "$OUT/ethucy-all/all" --data "$OUT/trajnet" --data "$OUT/synth:${SHIP_SYNTH:-1}" \
        --run "$1/ship" --init "$1/pretrain/model.egm" $2
}

# The goal-aware model (issue 25, docs/model.md "The goal token"): the same
# recipe with the navigation app's goal as a fourth stream (G). The
# synthetic walkers' own goals in pretraining; a real track's end in the
# folds and the ship run (`--goal-from app`); a fifth of the training
# samples without a goal, so the model also forecasts without one. Its
# folds and ship run are `runs/goal/`, a folder `closed-loop --model` reads.
GARCH="--modalities pose,semantics,goal --d-model 64 --ff 128 --enc-layers 2 --dec-layers 2"
GFINE="$GARCH --loss distance --mirror --epochs 4 --batch 256 --lr 3e-4 --lr-final 3e-5 --seed 1"

# The stages, in order (STAGES="goal base later ship" puts the goal-aware
# model first): `base` the shipped model's pretraining and folds, `ship`
# the shipped model; `goal` the goal-aware model's, and `later` its folds
# on where the wearer is 9 s on instead of the track's end (more than an
# app knows: the offline table only).
base() { pretrain "$OUT/runs" "$ARCH"; folds "$OUT/runs" "$FINE"; }
ship() { base; ship_run "$OUT/runs" "$FINE"; }
goal() { pretrain "$OUT/runs/goal" "$GARCH"; folds "$OUT/runs/goal" "$GFINE"; ship_run "$OUT/runs/goal" "$GFINE"; }
later() { folds "$OUT/runs/goal" "$GFINE" --into "$OUT/runs/later" --goal-from later; }

for stage in ${STAGES:-base goal later ship}; do
    case $stage in
        base | ship | goal | later) $stage ;;
        *) echo "recipe.sh: unknown stage \`$stage' (base, goal, later, ship)" >&2; exit 2 ;;
    esac
done
