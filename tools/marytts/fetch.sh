#!/usr/bin/env bash
# Fetch the MaryTTS 5.2.1 server jars (runtime, English, cmu-slt-hsmm voice) with Maven
# into a git-ignored folder (default .cache/marytts/lib; override with HMJAX_MARYTTS_LIB).
# Quick when already fetched: a stamp holds the pom's checksum.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
lib="${HMJAX_MARYTTS_LIB:-$repo/.cache/marytts/lib}"
stamp="$lib/.pom.sha256"
want="$(sha256sum "$here/pom.xml" | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && ls "$lib"/marytts-runtime-*.jar >/dev/null 2>&1; then
  exit 0
fi
command -v mvn >/dev/null || { echo "fetch.sh: maven (mvn) is not installed" >&2; exit 1; }
rm -rf "$lib"
mkdir -p "$lib"
log="$(mktemp)"
if ! mvn -q -B -f "$here/pom.xml" -DoutputDirectory="$lib" dependency:copy-dependencies >"$log" 2>&1; then
  cat "$log" >&2; rm -f "$log"; rm -rf "$lib"
  echo "fetch.sh: maven could not fetch the MaryTTS jars" >&2; exit 1
fi
rm -f "$log"
echo "$want" > "$stamp"
echo "MaryTTS jars in $lib ($(ls "$lib"/*.jar | wc -l) files)"
