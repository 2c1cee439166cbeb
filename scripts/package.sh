#!/usr/bin/env bash
# The board's .deb packages (docs/service.md), for x86_64 and aarch64, with
# cargo-deb ([package.metadata.deb] in Cargo.toml; installed at the pinned
# version below when missing), then the x86_64 one checked as an installer
# meets it, without installing it here: unpacked with `dpkg -x` into a
# temporary root, its own binary replays every shipped recording with its
# own profile and models, and each cue log must equal the repo build's on
# the same recording and profile; `systemd-analyze verify` checks the unit
# against that root. The packaged profile names its models absolutely
# (/usr/share/egonav/models/...); in the unpacked copy only, that one line
# is pointed into the root (checked to be the only change).
#
# Installs cargo-deb, systemd (for systemd-analyze), the cross linker when
# missing. .ci/run calls it after its release builds, which it reuses:
# the two `cargo build` below find them up to date. Both packages land in
# target/debian/ (egonav_VERSION_amd64.deb, egonav_VERSION_arm64.deb).
set -euo pipefail
cd "$(dirname "$0")/.."

CARGO_DEB_VERSION=3.8.0
AARCH64=aarch64-unknown-linux-gnu

if [ "$(cargo deb --version 2>/dev/null)" != "cargo-deb $CARGO_DEB_VERSION" ]; then
    cargo install cargo-deb --locked --version "$CARGO_DEB_VERSION"
fi
if ! command -v systemd-analyze >/dev/null || ! command -v aarch64-linux-gnu-gcc >/dev/null; then
    apt-get update -qq && apt-get install -y -qq systemd gcc-aarch64-linux-gnu libc6-dev-arm64-cross
fi
rustup target add "$AARCH64" >/dev/null 2>&1 || rustup target add "$AARCH64"
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc

# The runtime alone, no features (as the board build in .ci/run).
cargo build --release --locked
cargo build --release --locked --target "$AARCH64"

fail() {
    echo "package: $*" >&2
    exit 1
}

# cargo deb prints the package's path last; the binaries are stripped
# (host strip, and aarch64-linux-gnu-strip for the board's).
amd64=$(cargo deb --no-build --strip | tail -1)
arm64=$(cargo deb --no-build --strip --target "$AARCH64" | tail -1)

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# The libc6 version the package declares covers what each binary needs.
declared=$(dpkg-deb -f "$amd64" Depends | sed -n 's/.*libc6 (>= \([0-9.]*\)).*/\1/p')
[ -n "$declared" ] || fail "no libc6 version in Depends of $amd64"
for deb in "$amd64" "$arm64"; do
    root="$tmp/$(dpkg-deb -f "$deb" Architecture)"
    dpkg -x "$deb" "$root"
    dpkg-deb -e "$deb" "$root.control"
    for f in /usr/bin/egonav /etc/egonav/board.toml /etc/default/egonav \
        /usr/lib/systemd/system/egonav.service /usr/share/egonav/models/cxa-int8.egm \
        /usr/share/doc/egonav/README.md; do
        [ -f "$root$f" ] || fail "$deb: no $f"
    done
    for f in /etc/egonav/board.toml /etc/default/egonav; do
        grep -qx "$f" "$root.control/conffiles" || fail "$deb: $f is not a conffile"
    done
    needed=$(readelf -V --wide "$root/usr/bin/egonav" | grep -o 'GLIBC_[0-9.]*' | sed 's/GLIBC_//' | sort -uV | tail -1)
    dpkg --compare-versions "$needed" le "$declared" ||
        fail "$deb: the binary needs GLIBC $needed, the package declares libc6 >= $declared"
    echo "package: $deb ($(du -k "$deb" | cut -f1) kB): needs GLIBC $needed" >&2
done
[ "$(readelf -h "$tmp/amd64/usr/bin/egonav" | sed -n 's/ *Machine: *//p')" = "Advanced Micro Devices X86-64" ] ||
    fail "$amd64: not an x86-64 binary"
[ "$(readelf -h "$tmp/arm64/usr/bin/egonav" | sed -n 's/ *Machine: *//p')" = "AArch64" ] ||
    fail "$arm64: not an AArch64 binary"

# The x86_64 package runs from its unpacked root.
root="$tmp/amd64"
profile="$root/etc/egonav/board.toml"
cp "$profile" "$tmp/board.toml.packaged"
sed -i "s#^path = \"/usr/share/egonav/#path = \"$root/usr/share/egonav/#" "$profile"
[ "$(diff "$tmp/board.toml.packaged" "$profile" | grep -c '^[<>]')" = 2 ] ||
    fail "the model path of $profile was not the one line rewritten"
# The repo build's profile: the same text, the model from the repo's models/.
sed "s#^path = \"/usr/share/egonav/models/#path = \"$PWD/models/#" "$tmp/board.toml.packaged" > "$tmp/repo.toml"
for rec in sim-inputs/*.egr; do
    name=$(basename "$rec" .egr)
    "$root/usr/bin/egonav" replay "$rec" --config "$profile" --cues-out "$tmp/$name.pkg.jsonl" 2> "$tmp/$name.pkg.err" ||
        fail "$rec: the packaged egonav failed: $(tail -1 "$tmp/$name.pkg.err")"
    # The packaged model ran (a missing one would fall back to constant velocity on both sides).
    grep -q 'predictor cxa-int8' "$tmp/$name.pkg.err" ||
        fail "$rec: the packaged egonav did not use its model: $(head -3 "$tmp/$name.pkg.err")"
    target/release/egonav replay "$rec" --config "$tmp/repo.toml" --cues-out "$tmp/$name.repo.jsonl" 2> /dev/null
    cmp -s "$tmp/$name.pkg.jsonl" "$tmp/$name.repo.jsonl" ||
        fail "$rec: the packaged egonav's cue log differs from the repo build's"
    echo "package: $rec: $(wc -l < "$tmp/$name.pkg.jsonl") cue events, the same as the repo build's" >&2
done

# The unit against the unpacked root, with systemd's own units beside it
# (as on a board; the package's own files win). Any complaint fails.
for u in /usr/lib/systemd/system/*; do
    [ -e "$root/usr/lib/systemd/system/${u##*/}" ] || cp -a "$u" "$root/usr/lib/systemd/system/"
done
if ! out=$(systemd-analyze verify --root="$root" "$root/usr/lib/systemd/system/egonav.service" 2>&1) || [ -n "$out" ]; then
    fail "systemd-analyze verify: ${out:-failed}"
fi
echo "package: systemd-analyze verify: egonav.service clean" >&2
echo "package: built $amd64 and $arm64" >&2
