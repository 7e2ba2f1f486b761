/** \file Types.h
 * The map module's types as the tracker names them: frames, keyframes, map points and maps live
 * in orbis::map (owned by the Atlas); tracking works on them.
 */
#pragma once

#include "orbis/map/Atlas.h"
#include "orbis/map/Frame.h"
#include "orbis/map/Map.h"

namespace orbis::tracking {
using map::Atlas;
using map::Camera;
using map::Frame;
using map::FrameSensors;
using map::KeyFrame;
using map::Map;
using map::MapPoint;
using map::featuresInGrid;
using map::makeMonoFrame;
using map::makeStereoFrame;
}  // namespace orbis::tracking
