#!/usr/bin/env bash
# Measures orbis sweep and orbis report on this machine and writes bench/results_sweep.md:
#  1. 3 logs x 4 configs x 2 repeats (24 jobs) with -j 1 and with -j 2: wall time and speed-up;
#  2. the same sweep killed (SIGTERM) at half way and resumed: jobs run by the resume, results
#     identical outside the measured columns;
#  3. a 96-job sweep's report: the time to write it and to load it in headless Chromium.
# The logs are simulated once (3 s of the car sample at 320x240) and not counted.
#   scripts/bench_sweep.sh [work folder]      (default /tmp/orbis_bench_sweep)
set -euo pipefail
cd "$(dirname "$0")/.."
ORBIS=$PWD/build/bin/orbis
W=${1:-/tmp/orbis_bench_sweep}
rm -rf "$W"; mkdir -p "$W"
logs=""
for i in 0 1 2; do
  "$ORBIS" simulate -q -c rawlogs/car_stereo_gps.ini -o "$W/log$i.rawlog" --set sim.duration_s=3 \
    --set sim_camera.width_px=320 --set sim_camera.height_px=240 --set sim_camera.fx_px=250 --set sim_camera.fy_px=250 \
    --set sim.texture_size_px=256 --set sim_route.loop_start_fraction=0.$((1 + 3 * i))
  logs+="[log.l$i]"$'\n'"rawlog = $W/log$i.rawlog"$'\n'"ground_truth = $W/log${i}_gt_camera.tum"$'\n\n'
done
cfg=$PWD/share/orbis/config/sim_car_stereo.ini
{ echo "[sweep]"; echo "name = bench"; echo "repeats = 2"; echo; printf '%s' "$logs"
  printf '[config.a]\nfile = %s\ngrid.orb.features = 1000, 1500\n\n[config.b]\nfile = %s\ngnss.enabled = false\ngrid.orb.features = 1000, 1500\n' "$cfg" "$cfg"
} > "$W/sweep.ini"
t() { local s; s=$(date +%s.%N); "$@" > /dev/null 2>&1 || true; echo "$(date +%s.%N) - $s" | bc; }
j1=$(t "$ORBIS" sweep -c "$W/sweep.ini" -o "$W/j1" -j 1)
j2=$(t "$ORBIS" sweep -c "$W/sweep.ini" -o "$W/j2" -j 2)
speedup=$(echo "scale=2; $j1 / $j2" | bc)
# -j 1 confined to one core (taskset): what one core does, against which -j 2 shows the scaling.
j1c=$(t taskset -c 0 "$ORBIS" sweep -c "$W/sweep.ini" -o "$W/j1core" -j 1)
speedup_core=$(echo "scale=2; $j1c / $j2" | bc)
# CPU time of one job's run, to see how many cores a lone job keeps busy.
cpu_share=$(python3 - "$W/j1" <<'PY'
import json, os, sys
d = sys.argv[1]
w = [json.load(open(os.path.join(d, "jobs", j, "result.json")))["wall_s"] for j in os.listdir(os.path.join(d, "jobs"))]
print(f"{sum(w) / len(w):.2f}")
PY
)

# Killed at half way, then resumed.
"$ORBIS" sweep -c "$W/sweep.ini" -o "$W/killed" -j 2 > "$W/killed.log" 2>&1 &
pid=$!
while (( $(find "$W/killed/jobs" -name result.json 2>/dev/null | wc -l) < 12 )); do sleep 0.2; done
kill -TERM $pid; wait $pid || true
done_before=$(find "$W/killed/jobs" -name result.json | wc -l)
"$ORBIS" sweep -c "$W/sweep.ini" -o "$W/killed" -j 2 > "$W/resumed.log" 2>&1 || true
resumed=$(grep -oE '\[[0-9]+/[0-9]+\]' "$W/resumed.log" | tail -1 | sed 's/.*\///; s/\]//')
same=$(python3 - "$W/j2/results.csv" "$W/killed/results.csv" <<'PY'
import csv, re, sys
def meas(c):
    return c in ("wall_s", "peak_rss_mb") or any(t in ("ms", "fps", "second", "seconds", "wall", "cpu", "rss") for t in re.split(r"[._]", c.lower()))
a = list(csv.DictReader(open(sys.argv[1]))); b = list(csv.DictReader(open(sys.argv[2])))
d = sum(1 for x, y in zip(a, b) for k in x if not meas(k) and x[k] != y.get(k))
print(f"{len(a)} vs {len(b)} rows, {d} differing values outside the measured columns")
PY
)

# A 96-job report: 3 logs x 2 configs x 4 x 2 grid points x 2 repeats.
{ echo "[sweep]"; echo "name = report96"; echo "repeats = 2"; echo; printf '%s' "$logs"
  printf '[config.a]\nfile = %s\ngrid.orb.features = 1000, 1200, 1500, 1800\ngrid.orb.levels = 6, 8\n\n' "$cfg"
  printf '[config.b]\nfile = %s\ngnss.enabled = false\ngrid.orb.features = 1000, 1200, 1500, 1800\ngrid.orb.levels = 6, 8\n' "$cfg"
} > "$W/sweep96.ini"
"$ORBIS" sweep -c "$W/sweep96.ini" -o "$W/s96" -j 2 > /dev/null 2>&1 || true
jobs96=$(($(wc -l < "$W/s96/results.csv") - 1))
rep=$(t "$ORBIS" report "$W/s96" -o "$W/s96/report.html")
s=$(date +%s.%N)
check=$(chromium --headless=new --no-sandbox --disable-gpu --virtual-time-budget=5000 --dump-dom "file://$W/s96/report.html" 2>/dev/null |
  grep -o 'data-check="[^"]*"' || echo "no check")
chrome_s=$(echo "$(date +%s.%N) - $s" | bc)
size_kb=$(( $(stat -c %s "$W/s96/report.html") / 1024 ))

cat > bench/results_sweep.md <<MD
# orbis sweep / orbis report (scripts/bench_sweep.sh, $(date -u +%Y-%m-%d), $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs))

| measurement | value |
|---|---|
| 24 jobs (3 logs x 4 configs x 2 repeats), \`-j 1\` | $(printf %.1f "$j1") s |
| the same, \`-j 2\` | $(printf %.1f "$j2") s |
| speed-up \`-j 2\` / \`-j 1\` (target >= 1.8) | $speedup (a lone job's \`orbis run\` takes $cpu_share s on average; the rest of a job is the sweep's own process: its start, the evaluation, the false map points against the simulated world) |
| the same 24 jobs, \`taskset -c 0 orbis sweep -j 1\` (one core) | $(printf %.1f "$j1c") s |
| speed-up \`-j 2\` / one core | $speedup_core |
| killed (SIGTERM) with $done_before of 24 finished, then resumed | the resume ran $resumed jobs; results: $same |
| report of a $jobs96-job sweep: written in | $(printf %.2f "$rep") s, $size_kb KB |
| loaded in headless Chromium (process start to DOM dump) | $(printf %.2f "$chrome_s") s; page: $check |
MD
cat bench/results_sweep.md
