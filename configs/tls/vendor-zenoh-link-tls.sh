#!/usr/bin/env bash
# Makes DEST (default vendor/zenoh-link-tls): zenoh-link-tls 1.10.2 as published on
# crates.io, with zenoh-link-tls-2557.patch applied (the fix of eclipse-zenoh/zenoh
# issue 2557: the TLS link read and wrote one rustls connection from two tasks at
# once, which crashes or drops links mid-run; see docs/distributed.md).
# The workspace then uses it with, in the root Cargo.toml:
#     [workspace]  exclude = ["vendor/zenoh-link-tls"]
#     [patch.crates-io]  zenoh-link-tls = { path = "vendor/zenoh-link-tls" }
# Usage: configs/tls/vendor-zenoh-link-tls.sh [DEST]   (needs the crate in cargo's
# registry cache: `cargo fetch` on the unpatched workspace puts it there)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dest="${1:-vendor/zenoh-link-tls}"
shopt -s nullglob
srcs=("${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/zenoh-link-tls-1.10.2)
if [[ ${#srcs[@]} -eq 0 ]]; then
    echo "zenoh-link-tls 1.10.2 is not in cargo's registry cache: run \`cargo fetch\` first" >&2
    exit 1
fi
if [[ -e "$dest" ]]; then
    echo "$dest exists already" >&2
    exit 1
fi
mkdir -p "$dest"
cp -r "${srcs[0]}/Cargo.toml" "${srcs[0]}/README.md" "${srcs[0]}/src" "$dest/"
patch -p1 -d "$dest" < "$here/zenoh-link-tls-2557.patch"
# A path dependency's lints are not capped as a crates.io one's are: silence the
# deprecation warnings of the published source (rustls APIs deprecated after it was
# written) so that a build of the workspace is quiet (see its VENDORED.md).
cat >> "$dest/Cargo.toml" <<'LINTS'

# Added by asesim (configs/tls/vendor-zenoh-link-tls.sh): the published 1.10.2 source
# calls rustls APIs that rustls 0.23.3x deprecated (ring::default_provider,
# ServerConfig/ClientConfig::builder*, WebPkiClientVerifier::builder); crates.io
# dependencies have their lints capped by cargo, a path dependency does not, so
# without this every build of the workspace printed 7 warnings. Behaviour unchanged.
[lints.rust]
deprecated = "allow"
LINTS
echo "vendor-zenoh-link-tls: $dest (zenoh-link-tls 1.10.2 + the fix of zenoh issue 2557)"
