#!/usr/bin/env bash
# Installs the Debian packages surgnav needs (scripts/debian_packages.txt, plus any lists given as arguments),
# skipping what is already there. Run as root (or with sudo).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
lists=("$here/debian_packages.txt" "$@")
mapfile -t packages < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "${lists[@]}" | grep -v '^$')
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "surgnav: all ${#packages[@]} Debian packages already installed"
  exit 0
fi
echo "surgnav: installing ${missing[*]}"
SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
