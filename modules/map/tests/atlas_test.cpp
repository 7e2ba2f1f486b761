#include <gtest/gtest.h>

#include <atomic>
#include <set>
#include <stdexcept>
#include <thread>

#include "MapTestUtil.h"
#include "orbis/core/Error.h"
#include "orbis/map/Atlas.h"

using namespace orbis::map;

TEST(Atlas, IdsAreUniqueAcrossMapsAndAgents) {
  Atlas a(0), b(7);  // two agents, two id ranges
  const int m0 = a.createMap(), m1 = a.createMap(), n0 = b.createMap();
  EXPECT_EQ(m0, 0);
  EXPECT_EQ(m1, 1);
  EXPECT_EQ(n0, 7);
  EXPECT_EQ(a.currentMap(), m1);
  std::set<long> ids, point_ids;  // keyframe and point ids are two name spaces
  for (auto* atlas : {&a, &b})
    for (int m : atlas->mapIds()) {
      auto w = atlas->write(m);
      for (int k = 0; k < 3; ++k) {
        const long kf = w->addKeyFrame(test::frame(k, Eigen::Vector3d(k, 0, 0)));
        EXPECT_EQ(mapOf(kf), m);
        EXPECT_TRUE(ids.insert(kf).second) << kf;
        const long p = w->addMapPoint(Eigen::Vector3d(k, 0, 5), kf, 0);
        EXPECT_EQ(mapOf(p), m);
        EXPECT_TRUE(point_ids.insert(p).second) << p;
      }
    }
  // Map 0's ids are what a lone map always had: 0, 1, 2.
  EXPECT_EQ(a.read(m0)->keyframes().begin()->first, 0);
  EXPECT_EQ(localIndex(a.read(m1)->keyframes().rbegin()->first), 2);
  EXPECT_THROW(a.read(42), orbis::core::Error);
}

TEST(Atlas, EventsArriveAfterTheLockIsReleasedAndSubscribersMayReadTheMap) {
  Atlas atlas;
  std::vector<Event> seen;
  std::vector<size_t> keyframes_read;
  atlas.subscribe([&](const Event& e) {
    seen.push_back(e);
    // A listener that locks the map: this deadlocks if the event came under the writer's lock.
    keyframes_read.push_back(atlas.read(e.map)->keyframes().size());
  });
  const int m = atlas.createMap();
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0].kind, EventKind::MapStarted);
  long kf;
  {
    auto w = atlas.write(m);
    Frame f = test::frame(3, Eigen::Vector3d(1, 2, 3));
    f.left = cv::Mat(4, 4, CV_8U, cv::Scalar(7));
    f.sensors.gps = orbis::gnss::EnuFix{0.3, Eigen::Vector3d(1, 2, 3), 0.5};
    kf = w->addKeyFrame(f);
    w->announceKeyFrame(kf);
    w->announceKeyFrame(kf);  // once only
    EXPECT_EQ(seen.size(), 1u) << "delivered while the map was locked";
  }
  ASSERT_EQ(seen.size(), 2u);
  const Event& e = seen[1];
  EXPECT_EQ(e.kind, EventKind::KeyFrameInserted);
  EXPECT_EQ(e.keyframes.at(0).id, kf);
  EXPECT_EQ(e.keyframes.at(0).frame_id, 3);
  EXPECT_EQ(e.left.at<uint8_t>(0, 0), 7);
  ASSERT_TRUE(e.sensors.gps);
  EXPECT_DOUBLE_EQ(e.sensors.gps->sigma_m, 0.5);
  EXPECT_GT(e.sequence, seen[0].sequence);
  EXPECT_TRUE(atlas.read(m)->keyframe(kf).image_left.empty()) << "the keyframe keeps no image after its event";
  EXPECT_EQ(keyframes_read, (std::vector<size_t>{0, 1}));
  EXPECT_EQ(atlas.eventsPosted(), atlas.eventsDelivered());
}

TEST(Atlas, SubscribersSurviveNewMapsAndNestedWritesDeliverOnce) {
  Atlas atlas;
  std::vector<std::pair<EventKind, int>> seen;
  atlas.subscribe([&](const Event& e) { seen.emplace_back(e.kind, e.map); });
  const int m0 = atlas.createMap();
  {
    auto w = atlas.write(m0);
    w->announceKeyFrame(w->addKeyFrame(test::frame(0, Eigen::Vector3d::Zero())));
    const int m1 = atlas.createMap();  // while m0 is held: delivered after the outer release
    EXPECT_EQ(m1, 1);
    EXPECT_EQ(seen.size(), 1u);
  }
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen[1], std::make_pair(EventKind::KeyFrameInserted, m0));
  EXPECT_EQ(seen[2], std::make_pair(EventKind::MapStarted, 1));
}

TEST(Atlas, CullingIsAnnouncedOnlyForAnnouncedKeyFrames) {
  Atlas atlas;
  std::vector<EventKind> seen;
  atlas.subscribe([&](const Event& e) { seen.push_back(e.kind); });
  const int m = atlas.createMap();
  {
    auto w = atlas.write(m);
    const long a = w->addKeyFrame(test::frame(0, Eigen::Vector3d::Zero()));
    const long b = w->addKeyFrame(test::frame(1, Eigen::Vector3d(1, 0, 0)));
    w->announceKeyFrame(a);
    w->setBadKeyFrame(a);
    w->setBadKeyFrame(b);  // never announced: subscribers never heard of it
    w->announceKeyFrame(b);  // culled: not announced any more
  }
  EXPECT_EQ(seen, (std::vector<EventKind>{EventKind::MapStarted, EventKind::KeyFrameInserted, EventKind::KeyFrameCulled}));
}

TEST(Atlas, DispatcherDeliversOnItsOwnThreadInOrder) {
  Atlas atlas;
  std::vector<uint64_t> sequence;
  std::atomic<int> other_thread{0};
  const auto main_thread = std::this_thread::get_id();
  atlas.subscribe([&](const Event& e) {
    sequence.push_back(e.sequence);
    if (std::this_thread::get_id() != main_thread) ++other_thread;
    (void)atlas.read(e.map)->keyframes().size();
  });
  atlas.startDispatcher(2);
  const int m = atlas.createMap();
  for (int k = 0; k < 50; ++k) {
    auto w = atlas.write(m);
    w->announceKeyFrame(w->addKeyFrame(test::frame(k, Eigen::Vector3d(k, 0, 0))));
  }
  atlas.flush();
  EXPECT_EQ(sequence.size(), 51u);
  EXPECT_EQ(other_thread.load(), 51);
  for (size_t i = 1; i < sequence.size(); ++i) EXPECT_LT(sequence[i - 1], sequence[i]);
  atlas.stopDispatcher();
}

TEST(Atlas, SubscriberErrorsReachTheCaller) {
  for (bool threaded : {false, true}) {
    Atlas atlas;
    atlas.subscribe([](const Event& e) {
      if (e.kind == EventKind::KeyFrameInserted) throw std::runtime_error("subscriber failed");
    });
    if (threaded) atlas.startDispatcher(4);
    const int m = atlas.createMap();
    {
      auto w = atlas.write(m);
      w->announceKeyFrame(w->addKeyFrame(test::frame(0, Eigen::Vector3d::Zero())));
    }
    EXPECT_THROW(atlas.flush(), std::runtime_error) << (threaded ? "threaded" : "sequential");
    EXPECT_NO_THROW(atlas.stopDispatcher());
  }
}

TEST(Atlas, AnAccessThatWouldDeadlockIsAnError) {
  Atlas atlas;
  const int m = atlas.createMap(), other = atlas.createMap();
  {
    auto r = atlas.read(m);
    EXPECT_THROW(atlas.write(m), orbis::core::Error);  // a writer behind our own reader
    EXPECT_THROW(atlas.read(m), orbis::core::Error);   // a second shared lock may wait behind a queued writer
    EXPECT_NO_THROW(atlas.write(other));               // another map is fine
  }
  {
    auto w = atlas.write(m);
    EXPECT_THROW(atlas.apply(PoseCorrection::wholeMap(m, 0, orbis::core::Sim3(), "test")), orbis::core::Error);
  }
  EXPECT_TRUE(atlas.apply(PoseCorrection::wholeMap(m, 0, orbis::core::Sim3(), "test")).applied);  // once released
  auto moved = atlas.read(m);  // a moved-from reader leaves nothing behind
  EXPECT_NO_THROW(atlas.read(other));
}

TEST(Atlas, ASubscriberMayCorrectTheMapFromTheDispatcher) {
  // A back-end applying a correction from inside its callback, with a queue of one event: the
  // dispatcher must not wait for itself.
  Atlas atlas;
  int corrected = 0;
  atlas.subscribe([&](const Event& e) {
    if (e.kind != EventKind::KeyFrameInserted) return;
    const uint64_t generation = atlas.read(e.map)->generation();
    if (atlas.apply(PoseCorrection::wholeMap(e.map, generation, orbis::core::Sim3(), "backend")).applied) ++corrected;
  });
  atlas.startDispatcher(1);
  const int m = atlas.createMap();
  for (int k = 0; k < 20; ++k) {
    auto w = atlas.write(m);
    w->announceKeyFrame(w->addKeyFrame(test::frame(k, Eigen::Vector3d(k, 0, 0))));
  }
  atlas.flush();
  atlas.stopDispatcher();
  EXPECT_EQ(corrected, 20);
  EXPECT_EQ(atlas.read(m)->corrections(), 20);
}
