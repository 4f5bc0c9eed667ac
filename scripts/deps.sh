#!/usr/bin/env bash
# Installs sabo's build and test dependencies from Debian 12 packages (run as root).
set -euo pipefail
pkgs=(build-essential cmake libtbb-dev libeigen3-dev libhdf5-dev libspdlog-dev libcli11-dev
      doctest-dev libtomlplusplus-dev python3 python3-h5py python3-numpy
      python3-matplotlib)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "sabo: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
