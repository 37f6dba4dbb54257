#!/usr/bin/env bash
# SPDX-License-Identifier: GPL-3.0-or-later
# Build CPython 3.13 (the Python of Blender 5.1 and newer) into /opt/python3.13, for the Blender
# release tests on a Debian 12 machine, which packages no Python 3.13. The source is Debian's own
# source package of the next release (trixie), fetched with apt; built shared with an rpath so the
# interpreter finds its libpython without LD_LIBRARY_PATH. About 8 minutes on two cores.
# Usage: bash tools/ci/build_python313.sh [PREFIX]   (root, or sudo)
set -euo pipefail
PREFIX="${1:-/opt/python3.13}"
if [ -x "$PREFIX/bin/python3.13" ]; then echo "python3.13 already at $PREFIX"; exit 0; fi
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
LIST=/etc/apt/sources.list.d/matmorpher-trixie-src.list
echo "deb-src http://deb.debian.org/debian trixie main" | $SUDO tee "$LIST" >/dev/null
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends build-essential dpkg-dev pkg-config libssl-dev zlib1g-dev \
  libbz2-dev liblzma-dev libffi-dev libsqlite3-dev libreadline-dev libncurses-dev libgdbm-dev uuid-dev >/dev/null
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"; $SUDO rm -f "$LIST"' EXIT
cd "$WORK"
apt-get source --download-only python3.13 >/dev/null
tar xf "$(ls python3.13_*.orig.tar.* | grep -v "\.asc$" | head -n 1)"
cd Python-3.13*/
./configure --quiet --prefix="$PREFIX" --enable-shared --with-ensurepip=install LDFLAGS="-Wl,-rpath,$PREFIX/lib"
make -s -j"$(nproc)" >/dev/null
$SUDO make -s install >/dev/null
"$PREFIX/bin/python3.13" -c 'import ssl, sqlite3, zlib, lzma, bz2, ctypes; import sys; print("built", sys.version)'
