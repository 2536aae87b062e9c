#!/usr/bin/env bash
# Headless Chromium for the browser viewer's tests (tests/gltf/viewer.mjs), from the
# system's packages, never a browser download: present already (or $PRT_CHROMIUM), or
# installed with apt-get (after apt-get update, as a fresh machine needs; sudo when not root).
set -euo pipefail
for name in "${PRT_CHROMIUM:-}" chromium chromium-browser google-chrome; do
  if [ -n "$name" ] && command -v "$name" >/dev/null 2>&1; then exit 0; fi
done
if ! command -v apt-get >/dev/null 2>&1; then
  echo "Chromium is missing: install it with the system's package manager, or set PRT_CHROMIUM to its path" >&2
  exit 1
fi
sudo=""
if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
echo "Installing Chromium with apt-get, for the browser viewer's tests"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium
