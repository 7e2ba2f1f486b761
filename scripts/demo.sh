#!/usr/bin/env bash
# The main job on the bundled samples: simulate the car sample (20 s of stereo + GPS + IMU, made
# on first run in seconds), inspect it, track it with the stereo front-end, evaluate the
# trajectory against the simulator's exact ground truth, and inspect the GPS/IMU sample log.
# Prints where the results went.
set -euo pipefail
cd "$(dirname "$0")/.."
ORBIS=./build/bin/orbis
OUT=out
mkdir -p "$OUT"

# The sample's 20 s start before a corner (loop_start_fraction 0.2): a straight stretch alone
# would leave the roll about it free in the evaluation's alignment.
if [[ ! -f "$OUT/car/car.rawlog" || ! -f "$OUT/car/.turning" ]]; then
  "$ORBIS" simulate -c rawlogs/car_stereo_gps.ini -o "$OUT/car/car.rawlog" --set sim_route.loop_start_fraction=0.2
  touch "$OUT/car/.turning"
fi
"$ORBIS" inspect "$OUT/car/car.rawlog" -o "$OUT/car/inspect"
"$ORBIS" run -c share/orbis/config/sim_car_stereo.ini -i "$OUT/car/car.rawlog" -o "$OUT/car/run"
"$ORBIS" eval --gt "$OUT/car/car_gt_camera.tum" --est "$OUT/car/run/trajectory_tum.txt" --plot "$OUT/car/run/trajectory.png" \
  | tee "$OUT/car/run/eval.txt"
"$ORBIS" inspect rawlogs/sample_gps_imu.rawlog -o "$OUT/sample_gps_imu"

echo
echo "Results:"
echo "  $OUT/car/car.rawlog (+ car_Images/, car_gt_camera.tum, car_gt_body.tum, car_gps_truth.csv, car_grid.pgm)"
echo "  $OUT/car/inspect/          summary, GPS track (KML/GeoJSON/CSV), timeline, contact sheet"
echo "  $OUT/car/run/              trajectory (TUM, KITTI, lat/lon CSV, KML, GeoJSON), keyframes, frames.csv, summary.json, eval.txt, trajectory.png"
echo "  $OUT/sample_gps_imu/       summary, GPS track, timeline of the GPS+IMU sample"
