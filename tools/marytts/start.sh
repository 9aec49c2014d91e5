#!/usr/bin/env bash
# Start a MaryTTS 5.2.1 HTTP server on 127.0.0.1 (port $1, default 59125) in the
# foreground; fetches the jars first when needed. Stop it with kill <PID>.
#   tools/marytts/start.sh 59125 &  echo $! > mary.pid   ...   kill "$(cat mary.pid)"
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
lib="${HMJAX_MARYTTS_LIB:-$repo/.cache/marytts/lib}"
"$here/fetch.sh"
cd "$lib/.."  # Mary writes log/server.log under its working directory
exec java -Xmx1g -Dsocket.port="${1:-59125}" -Dserver=http -cp "$lib/*" marytts.server.Mary
