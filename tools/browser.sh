#!/usr/bin/env bash
# Makes a headless browser available to the report test (test/test_rate_report*.py):
# Debian's chromium, installed with apt-get when it is absent and we are root.
# Never fails set-up: without a browser the test is skipped, and the reason it
# prints is the one written here to the stamp file ($1).
set -u
stamp=${1:?stamp file}
mkdir -p "$(dirname "$stamp")"
for exe in chromium chromium-browser google-chrome; do
  if command -v "$exe" >/dev/null 2>&1; then
    echo "browser=$(command -v "$exe")" > "$stamp"
    exit 0
  fi
done
if [ "$(id -u)" != 0 ]; then
  echo "reason=chromium is not installed and set-up is not root (apt-get install chromium)" > "$stamp"
  exit 0
fi
echo "set-up: installing Debian's chromium for the report test (apt-get install chromium)"
if { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium; } \
     > "$stamp.log" 2>&1 && command -v chromium >/dev/null 2>&1; then
  echo "browser=$(command -v chromium)" > "$stamp"
else
  echo "reason=apt-get install chromium failed (see $stamp.log)" > "$stamp"
fi
exit 0
