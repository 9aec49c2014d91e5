#!/usr/bin/env bash
# Rebuild hmjax/serve/static/vendor/three.min.js (one minified, tree-shaken ES module of
# the classes entry.js exports) and vendor/three.LICENSE from the pinned, lock-filed
# three.js and esbuild. Builds in a temporary folder, so no node_modules lands in the repo.
# Usage: tools/three/build.sh          (needs node >= 18 and npm)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="$here/../../hmjax/serve/static/vendor"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp "$here/package.json" "$here/package-lock.json" "$here/entry.js" "$work/"
cd "$work"
npm ci --no-audit --no-fund --loglevel=error
version="$(node -p 'JSON.parse(require("fs").readFileSync("node_modules/three/package.json", "utf8")).version')"
revision="r${version#0.}"
revision="${revision%%.*}"
banner="/* three.js ${revision} (${version}), MIT licence (see three.LICENSE), https://threejs.org; tree-shaken subset for hmjax serve, built by tools/three/build.sh */"
mkdir -p "$out"
npx --no-install esbuild entry.js --bundle --format=esm --minify --target=es2020 \
  --legal-comments=none --banner:js="$banner" --outfile="$out/three.min.js" --log-level=warning
cp node_modules/three/LICENSE "$out/three.LICENSE"
ls -l "$out/three.min.js" "$out/three.LICENSE"
