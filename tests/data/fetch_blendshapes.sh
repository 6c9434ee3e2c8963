#!/usr/bin/env bash
# Fetch a real morph-target set made by another tool into a git-ignored cache.
#
#   tests/data/fetch_blendshapes.sh [CACHE_DIR]
#
# Source: Debian's `assimp-testmodels` package (assimp's test data, packaged under
# assimp's BSD-3-clause terms; see /usr/share/doc/assimp-testmodels/copyright in the
# .deb). We take the Khronos glTF sample "AnimatedMorphCube" from it: a cube exported
# by "glTF Tools for Unity" with two morph targets, "thin" and "angle", named on the
# targets' accessors. No package on PyPI or npm that we could find ships a real
# blend-shape set (see the library work notes); Debian's archive is reachable wherever
# the test set-up runs (it already installs the GL libraries from it).
#
# The e2e test tests/e2e/test_library_cli_blendshapes.py turns it into an OBJ set
# (neutral + one OBJ per target) and imports that through `mimesys library import`.
# Exit status: 0 fetched (or already cached), 3 when it cannot be fetched here.
set -euo pipefail

repo="$(cd "$(dirname "$0")/../.." && pwd)"
cache="${1:-${MIMESYS_CACHE:-$repo/.cache/mimesys}/blendshapes}"
dest="$cache/AnimatedMorphCube"
md2="$cache/sydney"
if [[ -f "$dest/AnimatedMorphCube.gltf" && -f "$dest/AnimatedMorphCube.bin" && -f "$md2/sydney.md2" ]]; then
    echo "$dest"
    exit 0
fi
if ! command -v apt-get >/dev/null || ! command -v dpkg-deb >/dev/null; then
    echo "fetch_blendshapes: needs apt-get and dpkg-deb (a Debian-family machine)" >&2
    exit 3
fi
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
if ! apt-get download assimp-testmodels >/dev/null 2>&1; then
    # a fresh machine may have no package lists yet; only root can refresh them
    if [[ "$(id -u)" == 0 ]]; then
        apt-get update >/dev/null 2>&1 || true
    fi
    if ! apt-get download assimp-testmodels >/dev/null 2>&1; then
        echo "fetch_blendshapes: 'apt-get download assimp-testmodels' failed" >&2
        exit 3
    fi
fi
deb="$(ls assimp-testmodels_*.deb)"
dpkg-deb -x "$deb" x
src="x/usr/share/assimp/models/glTF2/glTF-Sample-Models/AnimatedMorphCube-glTF"
mkdir -p "$dest.tmp"
cp "$src/AnimatedMorphCube.gltf" "$src/AnimatedMorphCube.bin" "$dest.tmp/"
{
    echo "package: $(dpkg-deb -f "$deb" Package) $(dpkg-deb -f "$deb" Version)"
    echo "path: /usr/share/assimp/models/glTF2/glTF-Sample-Models/AnimatedMorphCube-glTF/"
    (cd "$dest.tmp" && sha256sum AnimatedMorphCube.gltf AnimatedMorphCube.bin)
} >"$dest.tmp/SOURCE.txt"
rm -rf "$dest"
mv "$dest.tmp" "$dest"
# Irrlicht's "Sydney" (Quake II MD2, from Irrlicht's media, zlib-style Irrlicht licence, see
# sidney-source.txt): 198 key frames of one mesh in one vertex order, i.e. a vertex-animation
# blend-shape set made in another tool.
mkdir -p "$md2.tmp"
cp x/usr/share/assimp/models/MD2/sydney.md2 x/usr/share/assimp/models/MD2/sidney-source.txt "$md2.tmp/"
(cd "$md2.tmp" && sha256sum sydney.md2 >SOURCE.txt)
rm -rf "$md2"
mv "$md2.tmp" "$md2"
echo "$dest"
