#!/usr/bin/env bash
# Installs sabo's build dependencies from Debian 12 packages (run as root); `deps.sh test` also
# the readers the tests open the outputs with: ParaView (pvpython), a virtual X server for its
# rendering, Chromium for the report, and Slurm with munge (a one-node cluster for the sweep test).
set -euo pipefail
pkgs=(build-essential cmake libtbb-dev libeigen3-dev libhdf5-dev libspdlog-dev libcli11-dev
      doctest-dev libtomlplusplus-dev nlohmann-json3-dev python3 python3-h5py python3-numpy
      python3-matplotlib)
if [ "${1:-}" = test ]; then
  pkgs+=(python3-paraview xvfb xauth chromium fonts-dejavu-core slurm-wlm munge)
fi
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
