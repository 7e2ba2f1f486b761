/** \file Atlas.h
 * The single owner of every map of a run (later: of every agent). Maps are created here, never
 * destroyed during a run (a map abandoned after a long loss stays readable), and reached only
 * through scoped access: read() takes a shared lock, write() an exclusive one; both are released
 * when the returned object goes out of scope. Keyframe and map point ids are unique across the
 * maps of an Atlas (the map id is part of every id; Atlases of different agents are given
 * different first map ids).
 *
 * Events (Events.h) posted by a map while it is locked are delivered after the lock is released:
 * in sequential mode by the thread that released it, directly, before write() returns control;
 * in threaded mode (startDispatcher) by a dispatcher thread, through a bounded queue whose back
 * pressure is felt by the releasing thread (never while it holds a lock). Subscribers are the
 * Atlas's, so they survive new maps.
 *
 * Corrections (Correction.h) are applied by apply() in one pass under the map's write lock.
 */
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <exception>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <thread>
#include <vector>

#include "orbis/map/Correction.h"
#include "orbis/map/Events.h"
#include "orbis/map/Map.h"

namespace orbis::map {

class Atlas {
  struct Slot;

 public:
  /** `first_map_id`: the id of the first map created (ids of later maps follow); give each agent
   * of a multi-agent run its own range. */
  explicit Atlas(int first_map_id = 0);
  ~Atlas();
  Atlas(const Atlas&) = delete;
  Atlas& operator=(const Atlas&) = delete;

  /** A new empty map; becomes the current one. Posts MapStarted. */
  int createMap();
  /** The map tracking works on (-1 before the first createMap()). */
  int currentMap() const;
  /** The id the next createMap() will give. */
  int nextMapId() const;
  /** Every map id, oldest first. */
  std::vector<int> mapIds() const;
  bool hasMap(int map) const;

  /** Shared (read-only) access to one map for the lifetime of this object. */
  class Reader {
   public:
    const Map& operator*() const { return *map_; }
    const Map* operator->() const { return map_; }
    Reader(Reader&& o) noexcept;
    Reader& operator=(Reader&&) = delete;
    Reader(const Reader&) = delete;
    ~Reader();

   private:
    friend class Atlas;
    Reader(const Map* map, std::shared_mutex& m);
    const Map* map_;
    std::shared_lock<std::shared_mutex> lock_;
  };
  /** Exclusive access; on destruction the lock is released first, then the events the map
   * posted meanwhile are delivered (or queued for the dispatcher). */
  class Writer {
   public:
    Map& operator*() const { return *map_; }
    Map* operator->() const { return map_; }
    Writer(Writer&& o) noexcept : atlas_(o.atlas_), map_(o.map_), lock_(std::move(o.lock_)) { o.atlas_ = nullptr; }
    /** Write accesses this thread holds (events are delivered only when it holds none). */
    static int heldByThisThread();
    Writer& operator=(Writer&&) = delete;
    Writer(const Writer&) = delete;
    ~Writer();
    /** Releases the lock (and delivers events) before the end of the scope. */
    void release();

   private:
    friend class Atlas;
    Writer(Atlas* atlas, Map* map, std::shared_mutex& m);
    Atlas* atlas_;
    Map* map_;
    std::unique_lock<std::shared_mutex> lock_;
  };
  /** core::Error for an unknown map id, and for an access that would deadlock: write() (or read())
   * while this thread already holds an access to the same map. Release it first. */
  Reader read(int map) const;
  Writer write(int map);

  using Listener = std::function<void(const Event&)>;
  /** Adds a subscriber (called for every event of every map, in posting order); returns a handle
   * for unsubscribe(). Subscribe before the run starts: in threaded mode the dispatcher reads the
   * list without copying it. */
  int subscribe(Listener listener);
  void unsubscribe(int handle);

  /** Threaded mode: events go through a queue of at most `capacity` undelivered events to a
   * dispatcher thread. A thread releasing a Writer waits (lock-free) while the queue is over
   * capacity. */
  void startDispatcher(size_t capacity = 64);
  /** Delivers every queued event, stops the dispatcher and rethrows a subscriber's exception. */
  void stopDispatcher();
  /** Delivers the events posted so far (sequential mode: now, on this thread; threaded: waits
   * until the dispatcher has). Rethrows a subscriber's exception. */
  void flush();
  uint64_t eventsPosted() const;
  uint64_t eventsDelivered() const;

  /** Applies a correction batch to its map in one pass; posts PosesCorrected. A whole-map
   * similarity with a scale on a map whose scale is fixed (stereo) throws core::Error. */
  CorrectionResult apply(const PoseCorrection& correction);

 private:
  void post(Event&& e);
  void afterRelease();
  void deliverPending();
  void dispatcherLoop();
  Slot& slot(int map) const;

  mutable std::mutex maps_mutex_;
  std::map<int, std::unique_ptr<Slot>> maps_;
  int next_map_id_, current_ = -1;

  mutable std::mutex events_mutex_;
  std::condition_variable events_cv_;
  std::deque<Event> pending_;
  uint64_t posted_ = 0, delivered_ = 0;
  std::vector<std::pair<int, Listener>> listeners_;
  int next_listener_ = 0;
  std::mutex delivery_mutex_;
  std::atomic<std::thread::id> delivering_thread_{};
  std::atomic<std::thread::id> dispatcher_thread_{};
  std::exception_ptr listener_error_;
  std::thread dispatcher_;
  bool dispatching_ = false, stopping_ = false;
  size_t capacity_ = 64;
};

}  // namespace orbis::map
