#!/usr/bin/env bash
# Installs every system package moodflow needs to build, test and run its demo (Debian bookworm, as root).
# This is the one place that names system packages. Idempotent: re-running installs nothing new.
# Peers used only by the benchmarks (oneTBB, GStreamer) are installed by bench/install-peers.sh.
set -euo pipefail

packages=(
  # toolchain
  cmake g++ make ccache pkg-config git
  # engine
  libeigen3-dev libconcurrentqueue-dev libtomlplusplus-dev libcli11-dev libspdlog-dev libfmt-dev
  nlohmann-json3-dev
  # media / vision
  libopencv-dev opencv-data
  # media I/O: FFmpeg libraries, libsndfile + libsamplerate, PortAudio (ALSA), libjpeg-turbo, V4L2 headers
  libavformat-dev libavcodec-dev libavutil-dev libswresample-dev libswscale-dev
  libsndfile1-dev libsamplerate0-dev portaudio19-dev libasound2-dev libturbojpeg0-dev linux-libc-dev
  # independent references used by the tests (ffprobe) and fixture tools
  ffmpeg sox bc
  # head motion: keyword spotting (CMU PocketSphinx + its US English model); espeak-ng speaks the tests' words
  libpocketsphinx-dev pocketsphinx-en-us espeak-ng
  # tracking: dlib (HOG face detector, 68-point shape predictor model: iBUG 300-W, non-commercial use)
  libdlib-dev libdlib-data libblas-dev liblapack-dev libjpeg-dev zlib1g-dev
  # retargeting: glTF 2.0 / VRM rigs (morph-target names)
  libtinygltf-dev
  # tests and benches (SciPy: the independent NNLS reference)
  libgtest-dev libgmock-dev libbenchmark-dev python3 python3-scipy python3-yaml
  # moodflow batch: CSV lists (libcsv); a one-node Slurm cluster for its test (slurmctld, slurmd, munge)
  libcsv-dev slurmctld slurmd slurm-client munge
  # outputs: OSC for the VMC protocol (liblo), its reference receiver (oscdump)
  liblo-dev liblo-tools
  # the pitch reference (Praat itself)
  praat
  # the viewer and live monitor: their web server (Boost.Beast, header-only, in libboost-dev); the browser their
  # tests drive headless (Debian's Chromium, through puppeteer-core from npm)
  libboost-dev chromium
  # windows (the preview, moodflow enroll) tested on a virtual display, their keys typed by xdotool
  xvfb xdotool
)

# The glTF validator (npm gltf-validator, scripts/setup-tools.sh) runs on Node.js: Debian's, unless the machine
# already has a node and npm.
if ! command -v npm > /dev/null; then packages+=(nodejs npm); fi

if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps.sh: run as root (it calls apt-get)" >&2
  exit 1
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps.sh: all ${#packages[@]} packages already installed"
  exit 0
fi

echo "install-deps.sh: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
