#!/usr/bin/env bash
# Installs exactly the Debian 12 packages Orbis needs (idempotent: apt runs only when something
# is missing), then configures and builds Release into ./build.
#   ./scripts/setup.sh            install + build
#   ORBIS_BUILD_DIR=dir ./scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git
  # MRPT: only the module packages used (libmrpt-dev would drag in ROS1, VTK and Qt)
  libmrpt-obs-dev libmrpt-maps-dev libmrpt-io-dev libmrpt-config-dev libmrpt-poses-dev
  libmrpt-img-dev libmrpt-serialization-dev libmrpt-system-dev
  # OpenCV modules (not the libopencv-dev metapackage)
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev libopencv-features2d-dev
  libopencv-calib3d-dev libopencv-flann-dev libopencv-dnn-dev
  libeigen3-dev libceres-dev liboctomap-dev libgeographiclib-dev libexif-dev zlib1g-dev
  # nanoflann (header only): the k-d tree of the LiDAR ICP (mapping/src/Icp.cpp)
  libnanoflann-dev
  # jpeglib.h: the program replaces libjpeg's process-ending error handler (io/src/JpegGuard.cpp)
  libjpeg-dev
  libgtest-dev libcli11-dev nlohmann-json3-dev
  # rawlog-edit, rawlog-grabber, ros-map-yaml2mrpt, graph-slam, octomap's and PCL's tools, GDAL's
  # ogrinfo (KML, GeoJSON): the interoperability tests
  mrpt-apps octomap-tools pcl-tools gdal-bin
  # orbis sweep's engines and orbis report's check: GNU parallel, a single-node Slurm (started on
  # localhost by scripts/slurm_localhost.sh in the tests), headless Chromium
  parallel slurmctld slurmd slurm-client munge chromium
  # the memory check of old CObservationGPS objects (Cli.OldGpsObjectsReadNoFreedMemoryUnderValgrind)
  valgrind
  # ONNX models for the tests of the appearance module's onnx descriptor (made by a script)
  python3-onnx
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if ((${#missing[@]})); then
  echo "setup: installing ${#missing[@]} missing packages: ${missing[*]}"
  SUDO=""
  if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all ${#PACKAGES[@]} packages present"
fi

BUILD_DIR="${ORBIS_BUILD_DIR:-build}"
JOBS="${ORBIS_JOBS:-$(nproc)}"
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j "$JOBS"
echo "setup: built $BUILD_DIR/bin/orbis"
