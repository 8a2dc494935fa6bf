#!/usr/bin/env bash
# Builds the Lichtblick web app (the open-source fork of Foxglove Studio) from a checkout of
# its source, for tools/foxglove_frame.sh. Tested with Lichtblick v1.19.0:
#
#   git clone --depth 1 --branch v1.19.0 https://github.com/lichtblick-suite/lichtblick
#   tools/foxglove_frame/build_lichtblick.sh lichtblick      # -> lichtblick/web/.webpack
#
# Needs Node 20 with corepack (it brings the yarn the checkout names) and the npm registry;
# about 1.4 GB of node_modules. Edits to the checkout, none of which changes the web app:
# two resolutions so that it installs from the npm registry alone (@mcap/core 2.1.6, which
# the registry copy used here lacks, -> 2.1.7; @electron/node-gyp, fetched by the desktop
# app's packager from GitHub, -> node-gyp 10.2.0 from npm: the web app uses neither
# version-specifically), no source maps, and no type-check pass beside webpack (the release
# was type-checked upstream). Runs under nice: it takes both cores for a long while.
set -euo pipefail
src=${1:?usage: $0 LICHTBLICK_CHECKOUT}
cd "$src"
if [ ! -f packages/suite-web/src/webpackConfigs.ts ]; then
    echo "$0: $src is not a Lichtblick checkout (no packages/suite-web/src/webpackConfigs.ts)" >&2
    exit 1
fi
export COREPACK_ENABLE_DOWNLOAD_PROMPT=0 COREPACK_NPM_REGISTRY=${COREPACK_NPM_REGISTRY:-https://registry.npmjs.org}
export YARN_NPM_REGISTRY_SERVER=${YARN_NPM_REGISTRY_SERVER:-https://registry.npmjs.org}
# Browser and Electron downloads are not needed for the web app.
export ELECTRON_SKIP_BINARY_DOWNLOAD=1 PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 PUPPETEER_SKIP_DOWNLOAD=1 HUSKY=0
bin=$(mktemp -d)
trap 'rm -rf "$bin"' EXIT
corepack enable --install-directory "$bin"
export PATH="$bin:$PATH"
node -e '
const fs = require("fs");
const p = JSON.parse(fs.readFileSync("package.json", "utf8"));
p.resolutions = { ...p.resolutions, "@mcap/core": "2.1.7", "@electron/node-gyp": "npm:node-gyp@10.2.0" };
fs.writeFileSync("package.json", JSON.stringify(p, null, 2) + "\n");'
sed -i 's/prodSourceMap: "source-map"/prodSourceMap: false/' web/webpack.config.ts
sed -i 's/^      new ForkTsCheckerWebpackPlugin({$/      false \&\& new ForkTsCheckerWebpackPlugin({/' packages/suite-base/webpack.ts
nice -n 19 yarn install
nice -n 19 yarn web:build:prod
ls -d "$PWD/web/.webpack"
