#!/usr/bin/env bash
# The test suite under sanitizers (outside the default CI run: a sanitized build and run take
# about an hour on 2 cores). MRPT, OpenCV and Ceres are not instrumented; Orbis's own code is.
#   scripts/sanitize.sh            ASan + UBSan: the whole suite (build-asan/)
#   scripts/sanitize.sh thread     TSan: the threaded modes (build-tsan/): the map builder's worker,
#                                  the deferred local BA, the real-time mapper and back-end, the
#                                  Atlas's event dispatcher, the producer thread, and the default
#                                  mode's parallel extraction end to end (only the programs those
#                                  tests are in are built)
# Extra arguments go to ctest (e.g. -R Tracker).
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:-address}
[[ $# -gt 0 ]] && shift
case "$kind" in
  address)
    dir=build-asan
    flags="address,undefined"
    # MRPT's own leaks (static registries) are not Orbis's; UBSan findings stop the test.
    export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:${ASAN_OPTIONS:-}"
    export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:${UBSAN_OPTIONS:-}"
    filter=()
    targets=()
    ;;
  thread)
    dir=build-tsan
    flags="thread"
    # scripts/tsan.supp: findings inside third-party libraries (GDAL, loaded by OpenCV's codecs).
    export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/scripts/tsan.supp:${TSAN_OPTIONS:-}"
    filter=(-R "Background|Deferred|SequentialAndRealTime|RealTime|Threads|Producer|Atlas\\.|Cli.RunTracksASimulatedLog|Cli.StopSignals")
    targets=(orbis orbis_integration_tests orbis_map_tests orbis_tracking_tests orbis_mapping_tests orbis_pipeline_tests)
    ;;
  *)
    echo "usage: $0 [address|thread] [ctest args...]" >&2
    exit 2
    ;;
esac
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DORBIS_SANITIZE="$flags" >/dev/null
ninja -C "$dir" "${targets[@]}"
# The orbis program caps its address space by default; sanitizers reserve terabytes of it.
export ORBIS_MEMORY_LIMIT_MB=0
ctest --test-dir "$dir" --output-on-failure -j2 "${filter[@]}" "$@"
