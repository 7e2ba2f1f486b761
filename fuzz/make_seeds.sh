#!/usr/bin/env bash
# Writes the seed corpora of the six harnesses into DIR/seeds_<harness>/ from the project's own
# files, a short simulated log and (when ../shared is there) the dataset extracts, so a fuzz run
# can be repeated:  fuzz/make_seeds.sh /tmp/fuzz   (needs build/bin/orbis; takes about a minute)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: $0 DIR}
orbis=${ORBIS:-build/bin/orbis}
[[ -x $orbis ]] || { echo "$0: $orbis not built (ninja -C build orbis)" >&2; exit 1; }
mkdir -p "$out"
out=$(cd "$out" && pwd)
work=$out/work
rm -rf "$work" "$out"/seeds_*
mkdir -p "$work" "$out"/seeds_{ini,rawlog,import,vocabulary,mapfile,appmap}

# INI: every shipped configuration, grabber template and scenario.
cp share/orbis/config/*.ini "$out/seeds_ini/"
for f in share/orbis/grabber/*.ini rawlogs/*.ini; do cp "$f" "$out/seeds_ini/$(basename "$(dirname "$f")")_$(basename "$f")"; done

# A short simulated stereo + GPS + IMU log, a map of it and a tiny vocabulary.
"$orbis" simulate -q -c rawlogs/car_stereo_gps.ini --set sim.duration_s=2 -o "$work/car.rawlog"
"$orbis" run -q -c share/orbis/config/sim_car_stereo.ini -i "$work/car.rawlog" -o "$work/run" \
  --set run.max_frames=6 --set mapping.enabled=false --save-map "$work/m.orbismap" >/dev/null
"$orbis" vocab train -q --set vocabulary.branching=3 --set vocabulary.depth=2 -o "$work/v.voc" \
  "$work/car.rawlog" >/dev/null

# Rawlog: the first 4, 16 and 64 KB of each log (decompressed when gzip'ed).
head_of() {  # file, bytes -> stdout
  if [[ $(head -c2 "$1" | od -An -tx1 | tr -d ' ') == 1f8b ]]; then zcat "$1" 2>/dev/null | head -c "$2" || true
  else head -c "$2" "$1"; fi
}
logs=("$work/car.rawlog")
shared=../shared/datasets/mrpt_rawlogs
[[ -d $shared ]] && logs+=("$shared"/*.rawlog)
for log in "${logs[@]}"; do
  for kb in 4 16 64; do head_of "$log" $((kb * 1024)) >"$out/seeds_rawlog/$(basename "$log" .rawlog)_${kb}k"; done
done
# The fuzzer's earlier findings, among them MRPT 1.x CObservationGPS objects (versions 5-9, with a
# Topcon PZS message) that Orbis's own reader (modules/io/src/GpsCompat.cpp) reads.
for f in tests/data/fuzz_regressions/*.rawlog; do cp "$f" "$out/seeds_rawlog/regression_$(basename "$f" .rawlog)"; done

# Importers: the first byte picks the format (see fuzz_import.cpp).
imp=$out/seeds_import
seed() { { printf "\\x$(printf %02x "$1")"; cat; } >"$imp/$2"; }
seed 0 tum <<<"# t x y z qx qy qz qw
0.0 0 0 0 0 0 0 1
0.1 1 0.5 0 0 0 0.0998 0.995"
seed 1 kitti_poses <<<"1 0 0 0 0 1 0 0 0 0 1 0
1 0 0 0.8 0 1 0 0 0 0 1 0.1"
seed 2 euroc_gt <<<"#timestamp,p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []
1403715273262142976,0.878,2.142,0.947,0.06,-0.82,-0.05,-0.56
1403715273267142912,0.879,2.142,0.947,0.06,-0.82,-0.05,-0.56"
seed 3 auto <"$work/run/trajectory_tum.txt"
seed 4 gps_csv <<<"time,lat,lon,alt
0.0,36.7213,-4.4210,50.0
1.0,36.72135,-4.42095,50.2"
seed 5 imu_csv <<<"time,ax,ay,az,gx,gy,gz
0.00,0.1,0.0,9.81,0.001,0.0,0.01
0.01,0.1,0.0,9.80,0.001,0.0,0.01"
uav=../shared/datasets/uav_caliterra/images
if [[ -d $uav ]]; then
  n=0
  for j in "$uav"/*; do
    [[ $n -lt 2 ]] || break
    # EXIF lives in the first segments: 64 KB keeps it and a little of the image.
    head -c 65536 "$j" | seed 6 "jpeg_$n"
    n=$((n + 1))
  done
fi
seed 7 kitti_calib <<<"P0: 718.856 0 607.1928 0 0 718.856 185.2157 0 0 0 1 0
P1: 718.856 0 607.1928 -386.1448 0 718.856 185.2157 0 0 0 1 0"
seed 8 kitti_times <<<"0.000000e+00
1.036224e-01"
seed 9 euroc_yaml <<<"%YAML:1.0
sensor_type: camera
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375]
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]"
seed 10 oxts_data <<<"49.008644 8.398077 112.99 0.02 0.01 1.57 5.1 0.2 5.1 0.2 0.01 0.1 0.2 9.8 0.1 0.2 9.8 0.001 0.002 0.01 0.001 0.002 0.01 0.4 0.4 4 11 4 4 4"
seed 11 oxts_times <<<"2011-09-29 13:54:59.990872576
2011-09-29 13:55:00.094848256"
seed 12 date <<<"2026:12:18 01:02:03"
seed 12 pose <<<"[1.0 2.0 0.5 0.1 0.0 0.2]"

# Vocabulary and map file: the real files (the map file past its 32-byte header, after a byte
# with the section count the header claimed).
cp "$work/v.voc" "$out/seeds_vocabulary/small.voc"
{ head -c 13 "$work/m.orbismap" | tail -c 1; tail -c +33 "$work/m.orbismap"; } >"$out/seeds_mapfile/one_run"

# Appearance maps: a HOG map (format version 1) of four of the simulated log's images, and, with
# python3-onnx, one made by a block-mean network (version 2). The seed is the payload after the
# 32-byte header, after a byte that picks the version the harness's header claims (0: 1, 1: 2).
{
  echo "file,latitude_deg,longitude_deg"
  k=0
  for img in "$work"/car_Images/00000[0-3]_left.png; do
    echo "$img,$(printf '55.70%02d' "$k"),13.19"
    k=$((k + 1))
  done
} >"$work/images.csv"
"$orbis" appearance build -q -i "$work/images.csv" -o "$work/hog.appmap" >/dev/null
{ printf '\x00'; tail -c +33 "$work/hog.appmap"; } >"$out/seeds_appmap/hog_v1"
py=
for p in /usr/bin/python3 python3; do
  if "$p" -c 'import onnx' 2>/dev/null; then py=$p; break; fi
done
if [[ -n $py ]]; then
  "$py" modules/appearance/tests/make_onnx.py "$work/net.onnx" 1 48 64 4
  "$orbis" appearance build -q -i "$work/images.csv" -o "$work/onnx.appmap" --set appearance.descriptor=onnx \
    --set appearance.onnx_file="$work/net.onnx" --set appearance.image_width_px=64 \
    --set appearance.image_height_px=48 --set appearance.pca_dims=0 >/dev/null
  { printf '\x01'; tail -c +33 "$work/onnx.appmap"; } >"$out/seeds_appmap/onnx_v2"
else
  echo "$0: python3-onnx not installed: no onnx appearance-map seed" >&2
fi

rm -rf "$work"
for h in ini rawlog import vocabulary mapfile appmap; do
  echo "seeds_$h: $(ls "$out/seeds_$h" | wc -l) files, $(du -sk "$out/seeds_$h" | cut -f1) KB"
done
