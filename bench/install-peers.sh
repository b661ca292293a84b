#!/usr/bin/env bash
# Installs what the benchmark peers (bench/peers/) need: oneTBB for bench_peer_tbb and
# GStreamer 1.x (core + appsrc/appsink from plugins-base) for bench_peer_gst.
# Idempotent: installs only what is missing, runs `apt-get update` only then. Run as root.
set -euo pipefail

packages=(
  pkg-config
  libtbb-dev                       # oneTBB headers + TBBConfig.cmake
  libgstreamer1.0-dev              # gstreamer-1.0.pc; core elements (fakesrc, identity, queue, fakesink) come with libgstreamer1.0-0
  libgstreamer-plugins-base1.0-dev # gstreamer-app-1.0.pc (appsrc/appsink API)
  gstreamer1.0-plugins-base        # the appsrc/appsink elements' runtime plugin
  gstreamer1.0-tools               # gst-inspect-1.0 / gst-launch-1.0, for checking by hand
)

missing=()
for p in "${packages[@]}"; do
  if dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q '^install ok installed$'; then
    echo "install-peers: $p already installed"
  else
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  echo "install-peers: all peer dependencies present"
  exit 0
fi

if ((EUID != 0)); then
  echo "install-peers: need root to install: ${missing[*]}" >&2
  exit 1
fi

echo "install-peers: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install-peers: done"
