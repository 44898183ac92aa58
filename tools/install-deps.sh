#!/bin/sh
# Install the Debian packages the kit needs, only those that are missing.  Idempotent.
set -eu
PKGS="yade liggghts libliggghts3 libliggghts-dev libopenmpi-dev g++ openmpi-bin iproute2 python3-numpy python3-h5py python3-matplotlib python3-scipy python3-pytest python3-pil python3-openpyxl python3-hypothesis python3-distributed python3-pytest-xdist"
missing=""
for p in $PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
    echo "installing missing Debian packages:$missing" >&2
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq || true
    # shellcheck disable=SC2086
    $SUDO apt-get install -y -qq --no-install-recommends $missing >&2
fi
# the kit's LIGGGHTS add-on (GPL source in liggghts_inputs/addon/), compiled here once and cached in
# ~/.cache/shpbkit (a run builds it too if it is missing)
cd "$(dirname "$0")/.." && /usr/bin/python3 -m liggghts_inputs.addon >/dev/null
# the kit's per-step kernel for YADE runs (yade_scripts/native/), compiled once and cached the same way
/usr/bin/python3 -m yade_scripts.kernel >/dev/null
