#include "orbis/map/Atlas.h"

#include <vector>

#include "orbis/core/Error.h"

namespace orbis::map {

namespace {
thread_local int t_writers_held = 0;
/** The map locks this thread holds (read or write): taking one of them again would deadlock. */
thread_local std::vector<const std::shared_mutex*> t_locks_held;
void checkNotHeld(const std::shared_mutex& m, int map, const char* what) {
  for (const auto* h : t_locks_held)
    if (h == &m)
      throw core::Error(std::string("Atlas::") + what + "(" + std::to_string(map) +
                        "): this thread already holds an access to that map (it would deadlock); release it first");
}
void forget(const std::shared_mutex* m) {
  for (auto it = t_locks_held.rbegin(); it != t_locks_held.rend(); ++it)
    if (*it == m) {
      t_locks_held.erase(std::next(it).base());
      return;
    }
}
}  // namespace

std::string toString(EventKind k) {
  switch (k) {
    case EventKind::MapStarted: return "map_started";
    case EventKind::MapMerged: return "map_merged";
    case EventKind::KeyFrameInserted: return "keyframe_inserted";
    case EventKind::KeyFramesRefined: return "keyframes_refined";
    case EventKind::KeyFrameCulled: return "keyframe_culled";
    case EventKind::PosesCorrected: return "poses_corrected";
  }
  return "?";
}

struct Atlas::Slot {
  explicit Slot(int id) : map(id) {}
  Map map;
  mutable std::shared_mutex mutex;
};

Atlas::Atlas(int first_map_id) : next_map_id_(first_map_id) {
  if (first_map_id < 0 || first_map_id > kMaxMapId) throw core::Error("Atlas: first map id " + std::to_string(first_map_id) + " out of range");
}

Atlas::~Atlas() {
  try {
    stopDispatcher();
  } catch (...) {  // a subscriber's error: already reported by whoever stopped the run
  }
}

int Atlas::createMap() {
  int id;
  {
    std::lock_guard<std::mutex> lock(maps_mutex_);
    if (next_map_id_ > kMaxMapId) throw core::Error("Atlas: more than " + std::to_string(kMaxMapId) + " maps");
    id = next_map_id_++;
    auto slot = std::make_unique<Slot>(id);
    slot->map.setEventSink([this](Event&& e) { post(std::move(e)); });
    maps_.emplace(id, std::move(slot));
    current_ = id;
  }
  {
    Writer w = write(id);  // posts under the new map's lock, delivered on release like any event
    w->postMapStarted();
  }
  return id;
}

int Atlas::currentMap() const {
  std::lock_guard<std::mutex> lock(maps_mutex_);
  return current_;
}

int Atlas::nextMapId() const {
  std::lock_guard<std::mutex> lock(maps_mutex_);
  return next_map_id_;
}

std::vector<int> Atlas::mapIds() const {
  std::lock_guard<std::mutex> lock(maps_mutex_);
  std::vector<int> out;
  for (const auto& [id, s] : maps_) out.push_back(id);
  return out;
}

bool Atlas::hasMap(int map) const {
  std::lock_guard<std::mutex> lock(maps_mutex_);
  return maps_.count(map) > 0;
}

Atlas::Slot& Atlas::slot(int map) const {
  std::lock_guard<std::mutex> lock(maps_mutex_);
  auto it = maps_.find(map);
  if (it == maps_.end()) throw core::Error("Atlas: no map " + std::to_string(map));
  return *it->second;
}

Atlas::Reader Atlas::read(int map) const {
  Slot& s = slot(map);
  checkNotHeld(s.mutex, map, "read");
  return Reader(&s.map, s.mutex);
}

Atlas::Writer Atlas::write(int map) {
  Slot& s = slot(map);
  checkNotHeld(s.mutex, map, "write");
  return Writer(this, &s.map, s.mutex);
}


Atlas::Reader::Reader(const Map* map, std::shared_mutex& m) : map_(map), lock_(m) { t_locks_held.push_back(&m); }
Atlas::Reader::Reader(Reader&& o) noexcept : map_(o.map_), lock_(std::move(o.lock_)) {}
Atlas::Reader::~Reader() {
  if (lock_.owns_lock()) forget(lock_.mutex());
}

Atlas::Writer::Writer(Atlas* atlas, Map* map, std::shared_mutex& m) : atlas_(atlas), map_(map), lock_(m) {
  ++t_writers_held;
  t_locks_held.push_back(&m);
}

int Atlas::Writer::heldByThisThread() { return t_writers_held; }

void Atlas::Writer::release() {
  if (!atlas_) return;
  if (lock_.owns_lock()) {
    forget(lock_.mutex());
    lock_.unlock();
  }
  --t_writers_held;
  Atlas* a = atlas_;
  atlas_ = nullptr;
  a->afterRelease();
}

Atlas::Writer::~Writer() {
  try {
    release();
  } catch (...) {
    // A subscriber failed during delivery from a destructor: kept and rethrown by flush() / stopDispatcher().
  }
}

int Atlas::subscribe(Listener l) {
  std::lock_guard<std::mutex> lock(events_mutex_);
  listeners_.emplace_back(next_listener_, std::move(l));
  return next_listener_++;
}

void Atlas::unsubscribe(int handle) {
  std::lock_guard<std::mutex> lock(events_mutex_);
  for (auto it = listeners_.begin(); it != listeners_.end(); ++it)
    if (it->first == handle) {
      listeners_.erase(it);
      return;
    }
}

void Atlas::post(Event&& e) {
  std::lock_guard<std::mutex> lock(events_mutex_);
  e.sequence = posted_++;
  pending_.push_back(std::move(e));
  events_cv_.notify_all();
}

uint64_t Atlas::eventsPosted() const {
  std::lock_guard<std::mutex> lock(events_mutex_);
  return posted_;
}

uint64_t Atlas::eventsDelivered() const {
  std::lock_guard<std::mutex> lock(events_mutex_);
  return delivered_;
}

void Atlas::afterRelease() {
  // Still inside another write access of this thread (a new map created while tracking the old
  // one): its release delivers.
  if (t_writers_held > 0) return;
  // A subscriber that writes (a correction from inside its callback) runs on the dispatcher:
  // waiting there for the queue to drain would wait for itself.
  if (dispatcher_thread_.load() == std::this_thread::get_id()) return;
  std::unique_lock<std::mutex> lock(events_mutex_);
  if (dispatching_) {
    // Back pressure, with no map lock held: wait while the dispatcher is behind.
    events_cv_.wait(lock, [&] { return pending_.size() <= capacity_ || !dispatching_ || listener_error_; });
    return;
  }
  lock.unlock();
  deliverPending();
}

void Atlas::deliverPending() {
  // Sequential delivery on the releasing thread. A subscriber that writes to the map (a
  // correction) releases a Writer from inside its callback: its events join the queue and are
  // delivered by this loop, in order, not recursively.
  if (delivering_thread_.load() == std::this_thread::get_id()) return;
  std::lock_guard<std::mutex> delivery(delivery_mutex_);
  delivering_thread_.store(std::this_thread::get_id());
  struct Reset {
    std::atomic<std::thread::id>& id;
    ~Reset() { id.store(std::thread::id()); }
  } reset{delivering_thread_};
  for (;;) {
    Event e;
    std::vector<Listener> listeners;
    {
      std::lock_guard<std::mutex> lock(events_mutex_);
      if (pending_.empty() || listener_error_) return;
      e = std::move(pending_.front());
      pending_.pop_front();
      for (const auto& [h, l] : listeners_) listeners.push_back(l);
    }
    try {
      for (const auto& l : listeners) l(e);
    } catch (...) {
      std::lock_guard<std::mutex> lock(events_mutex_);
      listener_error_ = std::current_exception();
      return;
    }
    std::lock_guard<std::mutex> lock(events_mutex_);
    ++delivered_;
  }
}

void Atlas::startDispatcher(size_t capacity) {
  std::lock_guard<std::mutex> lock(events_mutex_);
  if (dispatching_) return;
  capacity_ = capacity ? capacity : 1;
  dispatching_ = true;
  stopping_ = false;
  dispatcher_ = std::thread([this] { dispatcherLoop(); });
}

void Atlas::dispatcherLoop() {
  dispatcher_thread_.store(std::this_thread::get_id());
  std::unique_lock<std::mutex> lock(events_mutex_);
  for (;;) {
    events_cv_.wait(lock, [&] { return stopping_ || !pending_.empty(); });
    if (pending_.empty() || listener_error_) {
      if (stopping_ || listener_error_) break;
      continue;
    }
    Event e = std::move(pending_.front());
    pending_.pop_front();
    events_cv_.notify_all();  // room in the queue
    const auto listeners = listeners_;
    lock.unlock();
    try {
      for (const auto& [h, l] : listeners) l(e);
    } catch (...) {
      lock.lock();
      listener_error_ = std::current_exception();
      events_cv_.notify_all();
      break;
    }
    lock.lock();
    ++delivered_;
    events_cv_.notify_all();
  }
}

void Atlas::stopDispatcher() {
  {
    std::lock_guard<std::mutex> lock(events_mutex_);
    if (!dispatching_) {
      if (listener_error_) std::rethrow_exception(std::exchange(listener_error_, nullptr));
      return;
    }
    stopping_ = true;
    events_cv_.notify_all();
  }
  dispatcher_.join();
  dispatcher_thread_.store(std::thread::id());
  std::lock_guard<std::mutex> lock(events_mutex_);
  dispatching_ = false;
  stopping_ = false;
  events_cv_.notify_all();
  if (listener_error_) std::rethrow_exception(std::exchange(listener_error_, nullptr));
}

void Atlas::flush() {
  if (dispatcher_thread_.load() == std::this_thread::get_id()) return;  // a subscriber: it would wait for itself
  bool threaded;
  {
    std::unique_lock<std::mutex> lock(events_mutex_);
    threaded = dispatching_;
    if (threaded) events_cv_.wait(lock, [&] { return (pending_.empty() && delivered_ >= posted_) || listener_error_; });
  }
  if (!threaded) deliverPending();
  std::lock_guard<std::mutex> lock(events_mutex_);
  if (listener_error_) std::rethrow_exception(std::exchange(listener_error_, nullptr));
}

CorrectionResult Atlas::apply(const PoseCorrection& c) {
  Writer w = write(c.map);
  return w->applyCorrection(c);
}

}  // namespace orbis::map
