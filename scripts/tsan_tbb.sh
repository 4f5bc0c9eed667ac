#!/usr/bin/env bash
# Builds Debian 12's own oneTBB (the source package of the libtbb-dev that sabo links) with
# ThreadSanitizer, into DIR (default build-tsan-tbb/), for the TSan build of sabo
# (-DSABO_TSAN=ON -DTBB_DIR=DIR/lib/cmake/TBB). TSan sees only the synchronisation of
# instrumented code: with Debian's uninstrumented libtbb it reports every task hand-off inside
# the library (hundreds of reports in one short run), none of them in sabo's code. Run as root:
# it adds Debian's source archive to apt's lists (the archive the binary packages come from)
# and installs dpkg-dev to unpack the package. Takes about 2 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=$(realpath -m "${1:-build-tsan-tbb}")
if [ -f "$dir/lib/cmake/TBB/TBBConfig.cmake" ]; then
  echo "sabo: oneTBB with ThreadSanitizer already in $dir"
  exit 0
fi
version=$(dpkg-query -W -f='${source:Version}' libtbb-dev)
src=/etc/apt/sources.list.d/sabo-debian-src.sources
if ! apt-get source --print-uris "onetbb=$version" > /dev/null 2>&1; then
  # The deb-src lines that match the binary archives this machine installs from.
  cat > "$src" <<'EOF'
Types: deb-src
URIs: http://deb.debian.org/debian
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb-src
URIs: http://deb.debian.org/debian-security
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
  apt-get update -qq
fi
dpkg-query -W -f='${Status}' dpkg-dev 2>/dev/null | grep -q "install ok installed" ||
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends dpkg-dev
work="$dir.src"
rm -rf "$work"
mkdir -p "$work"
(cd "$work" && apt-get source -qq "onetbb=$version" > source.log 2>&1) ||
  { cat "$work/source.log"; exit 1; }
tree=$(find "$work" -maxdepth 1 -mindepth 1 -type d -name 'onetbb-*' | head -1)
# TBB_SANITIZE is oneTBB's own option; TBB_STRICT=OFF because its -Werror stops at GCC's
# -Wtsan note on atomic_thread_fence (which TSan does not model).
cmake -S "$tree" -B "$work/build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTBB_TEST=OFF \
  -DTBB_EXAMPLES=OFF -DTBBMALLOC_BUILD=OFF -DTBBMALLOC_PROXY_BUILD=OFF -DTBB_STRICT=OFF \
  -DTBB_SANITIZE=thread -DCMAKE_INSTALL_PREFIX="$dir" > "$work/build.log" 2>&1 &&
  cmake --build "$work/build" -j"$(nproc)" >> "$work/build.log" 2>&1 &&
  cmake --install "$work/build" >> "$work/build.log" 2>&1 || { tail -40 "$work/build.log"; exit 1; }
rm -rf "$work"
echo "sabo: built oneTBB $version with ThreadSanitizer in $dir"
