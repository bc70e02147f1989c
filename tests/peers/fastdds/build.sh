#!/usr/bin/env bash
# Builds the Fast DDS peer into OUT (default target/peers/fastdds): types by fastddsgen from
# ros.idl, linked against Debian's libfastrtps 2.9. Exits 3 with a message when a tool is missing.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
OUT="${1:-$HERE/../../../target/peers/fastdds}"
for tool in fastddsgen g++; do
    command -v "$tool" >/dev/null || { echo "fastdds peer: $tool not found (apt-get install fastddsgen libfastrtps-dev g++)" >&2; exit 3; }
done
[ -f /usr/include/fastdds/dds/domain/DomainParticipant.hpp ] || { echo "fastdds peer: Fast DDS headers not found (apt-get install libfastrtps-dev)" >&2; exit 3; }
# Each build in a folder of its own, then one rename: tests running at once may build together.
mkdir -p "$OUT"
TMP="$(mktemp -d "$OUT/build.XXXXXX")"
trap 'rm -rf "$TMP"' EXIT
mkdir "$TMP/gen"
fastddsgen -replace -d "$TMP/gen" "$HERE/ros.idl" >&2
g++ -std=c++17 -O1 -w -I"$TMP/gen" -o "$TMP/fastdds_peer" "$HERE/peer.cpp" "$TMP/gen/ros.cxx" "$TMP/gen/rosPubSubTypes.cxx" -lfastrtps -lfastcdr -lpthread
mv -f "$TMP/fastdds_peer" "$OUT/fastdds_peer"
echo "$OUT/fastdds_peer"
