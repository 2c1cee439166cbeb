#!/usr/bin/env bash
# The `alsa` feature (live sound straight to the board's ALSA device): builds
# it and runs its tests. Needs libasound2-dev and pkg-config; no sound card
# (a missing device must be one clear line, ALSA's `null` device takes samples).
# Not part of .ci/run, which builds without the feature.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! pkg-config --exists alsa 2>/dev/null; then
    apt-get update -qq && apt-get install -y -qq libasound2-dev pkg-config
fi
cargo build --locked --features alsa
cargo test --locked --features alsa --test alsa_sink --test config
