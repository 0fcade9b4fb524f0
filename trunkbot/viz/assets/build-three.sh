#!/usr/bin/env bash
# Rebuild three.min.js (the 3-D library inlined into every `--render FILE.html` page) from npm.
# Needs node/npm; run from anywhere. The output is committed: trunkbot itself never runs npm.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
npm init -y >/dev/null
npm install --silent three@0.187.0 esbuild@0
cp "$here/three-entry.js" entry.js
npx esbuild entry.js --bundle --minify --format=iife --global-name=THREE --legal-comments=none \
  --outfile=three.bundle.min.js
{ printf '/* three.js r187 (npm three@0.187.0) and its OrbitControls, bundled and minified by esbuild from\n   three-entry.js (see build-three.sh). Copyright 2010-2026 three.js authors, MIT licence:\n   LICENSE-three.txt */\n'
  cat three.bundle.min.js; } > "$here/three.min.js"
cp node_modules/three/LICENSE "$here/LICENSE-three.txt"
