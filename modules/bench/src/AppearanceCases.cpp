// Bench cases of the appearance maps (issue 15): a simulated city drive without GPS pulled onto
// a map of street images taken under another sun; the same with repeated facades (no wrong
// alignment may be accepted); l1 against brute-force cosine on maps up to 40,000 entries; and
// maps of the shared real photos.
#include <mrpt/obs/CObservationStereoImages.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <random>

#include "CaseHelpers.h"
#include "orbis/appearance/AppearanceMap.h"
#include "orbis/appearance/PlaceRecognition.h"
#include "orbis/core/Error.h"
#include "orbis/core/Stats.h"
#include "orbis/core/Strings.h"
#include "orbis/eval/Metrics.h"
#include "orbis/eval/PaperMetrics.h"
#include "orbis/eval/Report.h"
#include "orbis/io/LocalFrame.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Trajectory.h"
#include "orbis/sim/Simulator.h"

namespace fs = std::filesystem;

namespace orbis::bench {

namespace {

using core::msSince;

io::LocalEnuFrame originFrame(const fs::path& origin_txt) {
  auto frame = eval::readOrigin(origin_txt.string());
  if (!frame) throw core::InputError(origin_txt.string() + ": no origin");
  return *frame;
}

/** The true camera position at `t` (nearest ground-truth pose within 0.06 s). */
std::optional<Eigen::Vector3d> truthAt(const io::Trajectory& gt, double t) {
  const io::StampedPose* p = io::nearestInTime(gt, t, 0.06);
  if (!p) return std::nullopt;
  return p->pose.translation();
}

appearance::AppearanceMap buildMap(const std::string& source, const appearance::AppearanceParams& p, const fs::path& out) {
  appearance::BuildOptions b;
  b.descriptor = p.spec();
  b.pca_dims = p.pca_dims;
  auto m = appearance::AppearanceMap::build(appearance::listGeoImages(source), b);
  m.write(out.string());
  return appearance::AppearanceMap::read(out.string());
}

struct PlaceStats {
  size_t recognised = 0, correct = 0, priors = 0, priors_correct = 0;
};

/** appearance_places.csv against the truth: a place is correct when its position (map frame,
 * through the geodetic frames into the simulator's) lies within `radius_m` of the camera. */
PlaceStats placeStats(const fs::path& csv, const io::LocalEnuFrame& map_frame, const io::LocalEnuFrame& sim_frame,
                      const io::Trajectory& gt, double radius_m) {
  PlaceStats s;
  std::ifstream f(csv);
  std::string line;
  std::getline(f, line);
  const auto header = core::split(line, ",");
  auto col = [&](const std::string& name) {
    return static_cast<size_t>(std::find(header.begin(), header.end(), name) - header.begin());
  };
  const size_t c_t = col("time_s"), c_use = col("use"), c_e = col("place_east_m"), c_n = col("place_north_m"), c_u = col("place_up_m");
  while (std::getline(f, line)) {
    const auto v = core::split(line, ",");
    if (v.size() < header.size() || v[c_use] == "low score") continue;
    const auto truth = truthAt(gt, std::stod(v[c_t]));
    if (!truth) continue;
    const Eigen::Vector3d llh = map_frame.toGeodetic({std::stod(v[c_e]), std::stod(v[c_n]), std::stod(v[c_u])});
    const Eigen::Vector3d p = sim_frame.toEnu(llh.x(), llh.y(), llh.z());
    const bool ok = (p - *truth).head<2>().norm() < radius_m;
    s.recognised++;
    s.correct += ok;
    if (v[c_use] == "prior") s.priors++, s.priors_correct += ok;
  }
  return s;
}

double pct(size_t a, size_t b) { return b ? 100.0 * static_cast<double>(a) / static_cast<double>(b) : 0.0; }

}  // namespace

std::vector<Metric> appearanceCityCase(const Options& o, const fs::path& w, bool repeated) {
  const std::string extra =
      repeated ? "[sim_world]\ncity_facade_textures = 1\ncity_repeated_blocks = true\n[sim_route]\nrandom_length_m = 1200\n" : "";
  const sim::SimConfig c = simConfig(o, "city_appearance.ini", extra);
  const fs::path rawlog = w / "city.rawlog";
  const auto sim_result = sim::simulate(c, rawlog.string());
  const auto gt = io::readTrajectory((w / "city_gt_camera.tum").string());
  const fs::path map_path = w / "city.appmap";
  const auto rc_with = runConfig(o, "sim_city_appearance.ini", "[appearance]\nmap_file = " + map_path.string() + "\n");
  const auto t0 = std::chrono::steady_clock::now();
  const auto amap = buildMap((w / "city_street_images" / "street_images.csv").string(), rc_with.appearance, map_path);
  const double ms_build = msSince(t0);
  const auto without = pipeline::run(runConfig(o, "sim_city_appearance.ini"), rawlog.string(), (w / "without").string());
  const auto with = pipeline::run(rc_with, rawlog.string(), (w / "with").string());
  eval::EvalParams ep;
  ep.align = "se3";
  const auto r0 = eval::evaluate(gt, io::readTum((w / "without" / "trajectory_tum.txt").string()), ep);
  const auto r1 = eval::evaluate(gt, io::readTum((w / "with" / "trajectory_tum.txt").string()), ep);
  // The run's geo-referenced trajectory (ENU, through the map: its scale corrected when
  // [appearance] estimate_scale), the product of a run with the map.
  const fs::path enu = w / "with" / "trajectory_enu_tum.txt";
  const double ate_enu = fs::exists(enu) ? eval::evaluate(gt, io::readTum(enu.string()), ep).ape.translation_m.rmse : -1;
  eval::EvalParams ep_sim3 = ep;
  ep_sim3.align = "sim3";
  const double ate0_sim3 = eval::evaluate(gt, io::readTum((w / "without" / "trajectory_tum.txt").string()), ep_sim3).ape.translation_m.rmse;
  const fs::path origin = w / "city_origin.txt";
  const bool geo = fs::exists(w / "with" / "keyframes_geo.csv");
  const double geo_kf = geo ? eval::geoKeyframeRmse((w / "with" / "keyframes_geo.csv").string(), origin.string(), gt) : -1;
  const double geo_frames = geo ? eval::geoKeyframeRmse((w / "with" / "trajectory_geo.csv").string(), origin.string(), gt) : -1;
  const io::LocalEnuFrame map_frame(amap.originLatitudeDeg(), amap.originLongitudeDeg(), amap.originAltitudeM());
  const PlaceStats ps = placeStats(w / "with" / "appearance_places.csv", map_frame, originFrame(origin), gt, 10.0);
  const auto& aj = with.json["appearance"];
  const auto m0 = aj["maps"].contains("0") ? aj["maps"]["0"] : nlohmann::json::object();
  const bool initialised = m0.value("initialised", false);
  long init_kf = -1;
  for (const auto& a : m0.value("attempts", nlohmann::json::array()))
    if (a.value("accepted", false)) init_kf = a.value("at_keyframe", -1L);
  std::vector<Metric> m{{"route length", "m", sim_result.route_length_m, 0, ""},
                        {"appearance map: street images", "", static_cast<double>(amap.size()), 0, ""},
                        {"appearance map build", "ms", ms_build, 0, ""}};
  if (!repeated) {
    m.push_back({"ATE RMSE (se3) without the appearance map", "m", r0.ape.translation_m.rmse, 0, ""});
    m.push_back({"ATE RMSE (sim3) without the appearance map", "m", ate0_sim3, 0, ""});
    m.push_back({"ATE RMSE (se3) with the map, SLAM frame (trajectory_tum.txt)", "m", r1.ape.translation_m.rmse, 0, ""});
    m.push_back({"ATE RMSE (se3) with the map, geo-referenced (trajectory_enu_tum.txt)", "m", ate_enu, 0, ""});
    m.push_back({"ATE geo-referenced with / se3 without", "", ate_enu / std::max(1e-9, r0.ape.translation_m.rmse), 0.40, "<="});
    m.push_back({"ATE geo-referenced with / sim3 without", "", ate_enu / std::max(1e-9, ate0_sim3), 0, ""});
    m.push_back({"drift from the start pose without (no alignment)", "%", r0.start_pose_drift_percent, 0, ""});
    m.push_back({"drift from the start pose with (no alignment)", "%", r1.start_pose_drift_percent, 0, ""});
    m.push_back({"geo-tag RMSE of the keyframes (horizontal, no alignment)", "m", geo_kf, 2.0, "<="});
    m.push_back({"geo-tag RMSE of every frame (horizontal, no alignment)", "m", geo_frames, 0, ""});
  } else {
    // A wrong alignment: the geo-tags land blocks away from the truth.
    const bool wrong = initialised && !(geo_kf >= 0 && geo_kf < 10.0);
    m.push_back({"alignment accepted", "", initialised ? 1.0 : 0.0, 0, ""});
    m.push_back({"wrong alignment accepted (geo-tag RMSE > 10 m)", "", wrong ? 1.0 : 0.0, 0, "<="});
    m.push_back({"geo-tag RMSE of the keyframes when accepted", "m", geo_kf, 0, ""});
  }
  m.push_back({"alignment initialised at keyframe", "", static_cast<double>(init_kf), 0, ""});
  m.push_back({"keyframes queried", "", aj.value("queries", 0.0), 0, ""});
  m.push_back({"recognised places (score >= min_score)", "", static_cast<double>(ps.recognised), 0, ""});
  m.push_back({"recognised-place precision (within 10 m)", "%", pct(ps.correct, ps.recognised), 0, ""});
  m.push_back({"place terms in the graph", "", static_cast<double>(ps.priors), 0, ""});
  m.push_back({"place-term precision (within 10 m)", "%", pct(ps.priors_correct, ps.priors), 0, ""});
  m.push_back({"ms per keyframe: descriptor (mean)", "ms", aj["timing_ms"]["descriptor"].value("mean", 0.0), 0, ""});
  m.push_back({"ms per keyframe: l1 place recognition (mean)", "ms", aj["timing_ms"]["l1"].value("mean", 0.0), 0, ""});
  m.push_back({"ms position graph (all solves with place terms)", "ms", aj["timing_ms"].value("position_graph", 0.0), 0, ""});
  return m;
}

std::vector<Metric> appearanceL1Case(const Options& o, const fs::path& w) {
  // A 2-minute city drive: its street images are the map, its camera frames (every second, under
  // the drive's own sun) the queries; a query is right when the image lies within 10 m. A second
  // city (another seed: other buildings and facades) gives the distractors of the 40,000-entry
  // map: its own street images, then random mixes of three of them with noise.
  sim::simulate(simConfig(o, "city_appearance.ini", "[sim]\nduration_s = 120\n[sim_imu]\nenabled = false\n"), (w / "city.rawlog").string());
  fs::create_directories(w / "other");
  sim::simulate(simConfig(o, "city_appearance.ini",
                          "[sim]\nseed = 11\nduration_s = 300\n[sim_imu]\nenabled = false\n[sim_camera]\nrate_hz = 0.2\n"),
                (w / "other" / "other.rawlog").string());
  const auto gt = io::readTrajectory((w / "city_gt_camera.tum").string());
  const appearance::AppearanceParams p = runConfig(o, "sim_city_appearance.ini").appearance;
  const appearance::DescriptorSpec spec = p.spec();
  auto rawOf = [&](const std::vector<appearance::GeoImage>& images) {
    Eigen::MatrixXf raw(spec.dims(), static_cast<Eigen::Index>(images.size()));
    for (size_t i = 0; i < images.size(); ++i)
      raw.col(static_cast<Eigen::Index>(i)) = appearance::describeImage(cv::imread(images[i].path, cv::IMREAD_GRAYSCALE), spec);
    return raw;
  };
  const auto map_images = appearance::listGeoImages((w / "city_street_images" / "street_images.csv").string());
  const auto other_images = appearance::listGeoImages((w / "other" / "other_street_images" / "street_images.csv").string());
  const Eigen::MatrixXf raw_map = rawOf(map_images), raw_other = rawOf(other_images);
  Eigen::MatrixXf all(raw_map.rows(), raw_map.cols() + raw_other.cols());
  all << raw_map, raw_other;
  const appearance::Projection P = appearance::learnProjection(all, p.pca_dims);
  const int dims = P.outputDims(spec.dims());
  const io::LocalEnuFrame sim_frame = originFrame(w / "city_origin.txt");
  const auto& g0 = map_images.front();
  auto small = appearance::AppearanceMap::empty(spec, P, dims, g0.latitude_deg, g0.longitude_deg, 0);
  std::vector<Eigen::Vector3d> entry_sim;
  for (size_t i = 0; i < map_images.size(); ++i) {
    appearance::AppearanceEntry e;
    e.image = map_images[i].name;
    e.latitude_deg = map_images[i].latitude_deg;
    e.longitude_deg = map_images[i].longitude_deg;
    small.append(e, P.apply(raw_map.col(static_cast<Eigen::Index>(i))));
    entry_sim.push_back(sim_frame.toEnu(e.latitude_deg, e.longitude_deg, map_images[i].altitude_m));
  }
  auto big = small;
  appearance::AppearanceEntry far;
  far.image = "distractor";
  for (Eigen::Index j = 0; j < raw_other.cols(); ++j) big.append(far, P.apply(raw_other.col(j)));
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(raw_other.cols()) - 1);
  std::normal_distribution<float> noise(0.f, 1.f);
  while (big.size() < 40000) {
    Eigen::VectorXf v = Eigen::VectorXf::Zero(raw_other.rows());
    for (int k = 0; k < 3; ++k) v += raw_other.col(pick(rng));
    v /= v.norm();
    for (Eigen::Index i = 0; i < v.size(); ++i) v[i] += 0.5f * noise(rng) / std::sqrt(static_cast<float>(v.size()));
    big.append(far, P.apply(v.normalized()));
  }
  std::vector<Eigen::VectorXf> queries;
  std::vector<Eigen::Vector3d> truth;
  {
    io::RawlogReader reader((w / "city.rawlog").string());
    io::RawlogItem item;
    double next = 0;
    while (reader.next(item)) {
      auto st = std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(item.observation);
      if (!st) continue;
      const double t = mrpt::Clock::toDouble(st->timestamp);
      const auto where = truthAt(gt, t);
      if (t >= next && where) {
        next = t + 1.0;
        queries.push_back(P.apply(appearance::describeImage(st->imageLeft.asCvMat<cv::Mat>(mrpt::img::SHALLOW_COPY), spec)));
        truth.push_back(*where);
      }
      st->imageLeft.unload();
      st->imageRight.unload();
    }
  }
  // The l1 method as configured (a working set checked against the whole map), and the path
  // over the whole map at every step: the same matches are expected, in less time.
  std::vector<int> whole_matches;
  auto measure = [&](const appearance::AppearanceMap& map, const std::string& method, const std::string& label, bool target,
                     bool whole = false) {
    appearance::RecognizerOptions ro = p.recognizer();
    ro.method = method;
    if (whole) ro.l1.working_set = 0;
    const appearance::PlaceRecognizer pr(map, ro);
    std::vector<double> ms, its;
    size_t right = 0, same = 0;
    std::vector<int> matches;
    for (size_t q = 0; q < queries.size(); ++q) {
      const auto r = pr.queryOnce(queries[q]);
      ms.push_back(r.ms);
      its.push_back(r.iterations);
      matches.push_back(r.match);
      if (r.match >= 0 && static_cast<size_t>(r.match) < entry_sim.size() &&
          (entry_sim[static_cast<size_t>(r.match)] - truth[q]).head<2>().norm() < 10)
        ++right;
    }
    const std::string name = label + " " + method + (whole ? " (whole map at every step)" : "");
    std::vector<Metric> out{{name + ": top-1 precision (within 10 m)", "%", pct(right, queries.size()), 0, ""},
                            {name + ": median ms per query", "ms", core::percentile(ms, 0.5), target ? 10.0 : 0.0,
                             target ? "<=" : ""},
                            {name + ": p95 ms per query", "ms", core::percentile(ms, 0.95), 0, ""}};
    if (method == "l1") out.push_back({name + ": median homotopy steps", "", core::percentile(its, 0.5), 0, ""});
    if (whole) {
      whole_matches = matches;
    } else if (method == "l1" && whole_matches.size() == matches.size()) {
      for (size_t q = 0; q < matches.size(); ++q) same += matches[q] == whole_matches[q];
      out.push_back({name + ": same match as the whole-map path", "%", pct(same, matches.size()), 0, ""});
    }
    return out;
  };
  std::vector<Metric> m{{"queries (one camera frame per second)", "", static_cast<double>(queries.size()), 0, ""},
                        {"street images of the city", "", static_cast<double>(map_images.size()), 0, ""},
                        {"street images of the other city (distractors)", "", static_cast<double>(other_images.size()), 0, ""},
                        {"descriptor dims (PCA on both cities' images)", "", static_cast<double>(dims), 0, ""}};
  for (const std::string method : {"l1", "cosine"}) {
    for (auto& x : measure(small, method, std::to_string(small.size()) + "-entry map", false)) m.push_back(x);
    if (method == "l1")
      for (auto& x : measure(big, method, "40,000-entry map", false, true)) m.push_back(x);
    for (auto& x : measure(big, method, "40,000-entry map", method == "l1")) m.push_back(x);
  }
  return m;
}

std::vector<Metric> appearancePhotosCase(const Options& o, const fs::path& w) {
  std::vector<Metric> m;
  const appearance::AppearanceParams p = runConfig(o, "sim_city_appearance.ini").appearance;
  // caliterra: each photo against the photos at least 5 images away (other survey lines),
  // right when their EXIF positions are within 20 m (the footprint is ~60 m), as the BoW case.
  const auto uav = fs::path(o.datasets_dir) / "uav_caliterra" / "images";
  const auto street = fs::path(o.datasets_dir) / "street_lund_geotagged";
  if (!fs::exists(uav) || !fs::exists(street)) throw core::InputError((fs::path(o.datasets_dir)).string() + ": uav_caliterra or street_lund_geotagged not found (../shared/datasets)");
  auto leaveOut = [&](const appearance::AppearanceMap& map, const std::string& label, size_t min_apart, double radius_m,
                      const std::vector<appearance::GeoImage>& images, int rotations) {
    for (const std::string method : {"l1", "cosine"}) {
      size_t right = 0, n = map.size();
      std::vector<double> ms;
      for (size_t q = 0; q < n; ++q) {
        auto sub = appearance::AppearanceMap::empty(map.descriptor(), map.projection(), map.dims(), map.originLatitudeDeg(),
                                                    map.originLongitudeDeg(), map.originAltitudeM());
        std::vector<size_t> index;
        for (size_t i = 0; i < n; ++i)
          if ((q > i ? q - i : i - q) >= min_apart) sub.append(map.entries()[i], map.descriptors().col(static_cast<Eigen::Index>(i))), index.push_back(i);
        appearance::RecognizerOptions ro = p.recognizer();
        ro.method = method;
        const auto r = appearance::PlaceRecognizer(sub, ro).queryBest(map.describeTurned(cv::imread(images[q].path, cv::IMREAD_GRAYSCALE), rotations));
        ms.push_back(r.ms);
        if (r.match >= 0 && (map.entries()[index[static_cast<size_t>(r.match)]].enu - map.entries()[q].enu).head<2>().norm() < radius_m) ++right;
      }
      m.push_back({label + " " + method + ": top-1 precision", "%", pct(right, n), 0, ""});
    }
  };
  const auto t0 = std::chrono::steady_clock::now();
  const auto photos = buildMap(uav.string(), p, w / "caliterra.appmap");
  m.push_back({"caliterra: photos in the map", "", static_cast<double>(photos.size()), 0, ""});
  m.push_back({"caliterra: build ms", "ms", msSince(t0), 0, ""});
  const auto uav_images = appearance::listGeoImages(uav.string());
  leaveOut(photos, "caliterra, other survey lines (within 20 m)", 5, 20.0, uav_images, 1);
  leaveOut(photos, "caliterra, other survey lines (within 20 m), query_rotations = 2", 5, 20.0, uav_images, 2);
  const auto lund = buildMap(street.string(), p, w / "lund.appmap");
  m.push_back({"Lund street: photos in the map", "", static_cast<double>(lund.size()), 0, ""});
  m.push_back({"Lund street: extent east", "m", lund.summary()["extent_m"]["east"].get<double>(), 0, ""});
  m.push_back({"Lund street: extent north", "m", lund.summary()["extent_m"]["north"].get<double>(), 0, ""});
  leaveOut(lund, "Lund street, leave-one-out (within 15 m)", 1, 15.0, appearance::listGeoImages(street.string()), 1);
  return m;
}

}  // namespace orbis::bench
