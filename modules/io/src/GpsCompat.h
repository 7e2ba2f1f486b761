/** \file GpsCompat.h (internal)
 * A memory-safe reader for old `CObservationGPS` objects, registered in MRPT's class registry in
 * place of MRPT's own factory entry.
 *
 * MRPT 2.5's `CObservationGPS::serializeFrom` reads serialisation versions 5-9 (logs written by
 * MRPT 1.x, with a Topcon PZS message) through freed memory: it stores the new message in the
 * message list through `gnss_message_ptr`'s copying assignment, which deletes the original, then
 * reads the PZS fields into the deleted original. The write lands in freed heap memory, and the
 * message kept in the list holds only default values (latitude and longitude 0). fuzz_rawlog found
 * it (fuzz/README.md); valgrind sees it in the release build.
 *
 * The replacement is a subclass of `CObservationGPS` (same runtime class id, so `IS_CLASS`,
 * `dynamic_pointer_cast` and writing a log back are unchanged) whose reader handles versions 1-9
 * itself, field for field in MRPT 2.5's order, and hands versions 0, 10 and 11 to MRPT.
 */
#pragma once

namespace orbis::io::detail {

/** Registers the safe reader under `mrpt::obs::CObservationGPS` (and its name without the
 * namespace, which old logs use). Idempotent and thread-safe; re-registers it if something
 * registered MRPT's own factory again since. */
void installSafeGpsReader();

/** True when reading a `CObservationGPS` from a stream goes through the safe reader. */
bool safeGpsReaderInstalled();

}  // namespace orbis::io::detail
