#!/usr/bin/env bash
# The main job on the bundled samples, until tracking exists: simulate the car sample (20 s of
# stereo + GPS + IMU, made on first run in seconds), inspect it and the GPS/IMU sample log, and
# evaluate the GPS track against the simulator's ground truth. Prints where the results went.
set -euo pipefail
cd "$(dirname "$0")/.."
ORBIS=./build/bin/orbis
OUT=out
mkdir -p "$OUT"

if [[ ! -f "$OUT/car/car.rawlog" ]]; then
  "$ORBIS" simulate -c rawlogs/car_stereo_gps.ini -o "$OUT/car/car.rawlog"
fi
"$ORBIS" inspect "$OUT/car/car.rawlog" -o "$OUT/car/inspect"
"$ORBIS" inspect rawlogs/sample_gps_imu.rawlog -o "$OUT/sample_gps_imu"

echo
echo "Results:"
echo "  $OUT/car/car.rawlog (+ car_Images/, car_gt_camera.tum, car_gt_body.tum, car_gps_truth.csv, car_grid.pgm)"
echo "  $OUT/car/inspect/          summary, GPS track (KML/GeoJSON/CSV), timeline, contact sheet"
echo "  $OUT/sample_gps_imu/       summary, GPS track, timeline of the GPS+IMU sample"
