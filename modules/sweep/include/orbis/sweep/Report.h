/** \file Report.h
 * `orbis report`: one self-contained HTML page (SVG plots inline, a few lines of script for the
 * sortable table and a self-check; nothing fetched at view time).
 *
 * For a sweep folder (results.json, sweep.json): the results table, metric-vs-parameter plots for
 * every numeric grid key, box plots over repeats, trajectory overlays against ground truth (ENU,
 * aligned as `orbis eval` aligns), the position error coloured on the path, the GPS-SLAM paper's
 * table for the sweep's A/B config pairs, and the provenance (Orbis, machine, sweep INI, effective
 * configs). For one `orbis run` folder (summary.json): its summary, trajectory, geo track, time
 * per frame and the occupancy grid.
 *
 * On load the page checks itself: every `svg.plot` must hold drawn data; the result goes to the
 * body's `data-check` attribute ("ok plots=N load_ms=T", or "empty ...") and to console.error
 * when a plot is empty, so a headless browser can verify it.
 */
#pragma once

#include <string>

namespace orbis::sweep {

/** Writes the report of `folder` (a sweep or a run folder) to `html_path`; core::InputError when
 * the folder is neither. */
void writeReport(const std::string& folder, const std::string& html_path);

}  // namespace orbis::sweep
