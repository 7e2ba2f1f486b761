#!/usr/bin/env bash
# Behaviour check for refactors: runs the sequential (--threads 0) pipeline on the four logs whose
# trajectories must stay bit-identical (KITTI snippet, 1 km simulated car, simulated hard UAV with
# GPS, caliterra UAV photos) plus the hard simulated car with GPS, and writes their outputs under
# DIR. Compare two such folders with `bench/identity.sh --compare A B`.
#   bench/identity.sh DIR [ORBIS]      (logs are simulated/imported into DIR/logs once)
#   bench/identity.sh --compare A B    diff of every trajectory / keyframe / map point file
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ "${1:-}" == "--compare" ]]; then
  status=0
  for run in "$2"/runs/*/; do
    name=$(basename "$run")
    for f in trajectory_tum.txt keyframes_tum.txt map_points.csv trajectory_geo.csv; do
      [[ -f "$run/$f" ]] || continue
      if cmp -s "$run/$f" "$3/runs/$name/$f"; then echo "identical  $name/$f"; else echo "DIFFERENT  $name/$f"; status=1; fi
    done
  done
  exit $status
fi
DIR=$1
ORBIS=${2:-./build/bin/orbis}
DATA=../shared/datasets
LOGS=$DIR/logs
mkdir -p "$LOGS" "$DIR/runs"
if [[ ! -f "$LOGS/car1km.rawlog" ]]; then
  "$ORBIS" simulate -c rawlogs/car_stereo_gps.ini --set sim.duration_s=0 --set sim_route.laps=1 -o "$LOGS/car1km.rawlog"
  "$ORBIS" simulate -c rawlogs/uav_gps_hard.ini -o "$LOGS/uav.rawlog"
  "$ORBIS" simulate -c rawlogs/car_gps_hard_short.ini -o "$LOGS/carhard.rawlog"
  [[ -d $DATA/kitti_odometry_snippet ]] && "$ORBIS" import kitti $DATA/kitti_odometry_snippet -o "$LOGS/kitti.rawlog" --gt "$LOGS/kitti_gt.tum"
  [[ -d $DATA/uav_caliterra/images ]] && "$ORBIS" import images -c share/orbis/config/import_uav_photos.ini $DATA/uav_caliterra/images -o "$LOGS/caliterra.rawlog"
fi
run() {  # name config log
  [[ -f "$LOGS/$3" ]] || { echo "identity: $3 missing, skipped"; return; }
  "$ORBIS" run -c "share/orbis/config/$2" -i "$LOGS/$3" -o "$DIR/runs/$1" --threads 0 > "$DIR/runs/$1.log" 2>&1 || echo "identity: $1 exited $?"
}
run kitti kitti_stereo.ini kitti.rawlog &
run car1km sim_car_stereo.ini car1km.rawlog
wait
run uav sim_uav_mono.ini uav.rawlog &
run carhard sim_car_stereo.ini carhard.rawlog
wait
run caliterra uav_photos_mono.ini caliterra.rawlog
echo "identity: outputs in $DIR/runs"
