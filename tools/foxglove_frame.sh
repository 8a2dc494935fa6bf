#!/usr/bin/env bash
# The README's picture of the Foxglove scene, docs/img/missiles_on_lichtblick.png: the default
# run (the missiles-on case, configs/scenarios/f16_missiles_on.toml, as ./launch.sh runs it;
# run here in-process, which records the same bytes) opened in Lichtblick (the open-source
# fork of Foxglove Studio) with the scenario's shipped layout, configs/foxglove/f16_missiles_on.json,
# in headless Chromium, played from the start to the end of the run as a user presses play
# (or opened paused at simulation time T if given).
#
#   tools/foxglove_frame.sh LICHTBLICK_WEB_BUILD [T]
#
# LICHTBLICK_WEB_BUILD: the web/.webpack folder that tools/foxglove_frame/build_lichtblick.sh
# makes from a Lichtblick checkout (v1.19.0 tested). Also needs: Chromium (Debian: apt-get
# install chromium; CHROMIUM=path to use another), Node 20 and npm (`npm ci --prefix
# tools/foxglove_frame` installs puppeteer-core, done here when missing). None of this is
# needed by the tests. See docs/foxglove.md, "A picture of the scene".
set -euo pipefail
app=${1:?usage: $0 LICHTBLICK_WEB_BUILD [T]}
time_args=()
if [ $# -ge 2 ]; then
    time_args=(--time "$2")
fi
app=$(cd "$app" && pwd)
cd "$(dirname "$0")/.."
asesim=${ASESIM:-target/release/asesim}
chromium=${CHROMIUM:-$(command -v chromium || command -v chromium-browser || true)}
if [ -z "$chromium" ]; then
    echo "$0: no chromium on PATH (Debian: apt-get install chromium), or set CHROMIUM" >&2
    exit 1
fi
if [ ! -x "$asesim" ]; then
    cargo build --release -p asesim
fi
if [ ! -d tools/foxglove_frame/node_modules/puppeteer-core ]; then
    PUPPETEER_SKIP_DOWNLOAD=1 npm ci --prefix tools/foxglove_frame
fi
out=docs/img/missiles_on_lichtblick.png
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$asesim" run configs/scenarios/f16_missiles_on.toml --in-process --out "$tmp/f16_missiles_on.mcap"
mkdir -p docs/img
node tools/foxglove_frame/shot.mjs --app "$app" --chromium "$chromium" \
    --mcap "$tmp/f16_missiles_on.mcap" --layout configs/foxglove/f16_missiles_on.json \
    "${time_args[@]}" --out "$out"
bytes=$(stat -c %s "$out")
echo "$out: $bytes bytes"
if [ "$bytes" -ge 200000 ]; then
    echo "$0: $out is $bytes bytes, over the README's 200 KB" >&2
    exit 1
fi
