#pragma once
/// \file
/// Many users in one process, without a transport (torch-free header). Each user has an
/// EmotionManager of their own (adapters, state directory `STATE_ROOT/users/NAME`, log) on one
/// shared copy of the base policy's frozen weights (SharedBase); their updates run one at a time on
/// one shared UpdateThread. A user's first request loads their state on a loader thread and saves
/// run on a saver thread, so that nobody else's decisions wait; the turns pending for all users are
/// decided together, in one pass through the shared frozen layers (decide_across). At `max_users`,
/// a new user's first request releases the least recently used idle user (saved and closed on the
/// saver thread; their state reloads when they come back); when none is idle, the new user's
/// requests wait up to `admission_wait_s` for one to become idle, then get `too_many_users`, while
/// everybody else is served. `grpo serve` is this service behind ZeroMQ sockets (docs/robot.md).
///
/// One thread, the transport's, calls every member. Each request is submitted with a ticket the
/// caller chooses (to find its client again); each gets exactly one reply, tagged with its ticket,
/// carrying `"user"`, in request order for one user (users' replies interleave).
///
///     grpo::online::ServiceOptions so;
///     so.online.policy_dir = "models/default/sft";
///     so.online.init_adapters = "models/default/grpo";
///     so.state_root = "states";
///     grpo::online::Service service(so);   // loads the shared base; throws when it cannot
///     service.submit(1, "ann", grpo::online::parse_request(R"({"type": "turn", "id": "t1", "human": "hi"})"));
///     while (running) {
///       for (auto& r : service.pump()) send_to(r.ticket, r.reply);       // decision, ack, stats, error
///       for (auto& e : service.take_events()) publish(e.user, e.event);  // {"type": "update", ...}
///       service.wait(std::chrono::milliseconds(10));                     // or the transport's own poll
///     }
///     auto last = service.finish();  // replies to what still waited; every user's final checkpoint
///
/// Error replies (docs/protocol.md, "grpo serve"): `too_many_users` (no room within
/// admission_wait_s), `overloaded` (max_queue requests already wait for that user), `internal`
/// with "user state: ..." when a user's state cannot be opened (the user is not held; a later
/// request tries again), `bad_request` for a user name that is not one. Messages name the limits by
/// `grpo serve`'s flags (`--max-users`, `--admission-wait`, `--max-queue`).

#include "grpo/online/emotion_manager.hpp"
#include "grpo/online/protocol.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace grpo::online {

/// 1..64 of [A-Za-z0-9._-], not starting with '.': a directory name under `STATE_ROOT/users` that no
/// request can use to reach outside it.
inline bool is_user_name(const std::string& u) {
  return !u.empty() && u.size() <= 64 && u.front() != '.' &&
         u.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-") == std::string::npos;
}

struct ServiceOptions {
  /// Every user's learning options. `state_dir` is set per user (STATE_ROOT/users/NAME), `seed`
  /// to user_seed(seed, NAME) (a new state's draws are the user's own), `update_thread` and
  /// `shared_base` to the service's; `sync_updates` is refused (every decision would wait).
  OnlineOptions online;
  std::string state_root;        ///< created when missing
  int max_users = 16;            ///< users held in memory at once (loading ones count)
  double admission_wait_s = 30;  ///< how long a new user waits for room; 0: too_many_users at once
  int max_batch = 32;            ///< pending turns decided in one pass, across users
  int max_queue = 1024;          ///< requests that may wait for one user (more: overloaded)
  /// One line for each user loaded, not loadable, released, or whose checkpoint failed (called on
  /// the transport's thread, from pump() and finish()); none when empty.
  std::function<void(const std::string&)> on_notice;
};

/// The reply to the request submitted with `ticket`.
struct ServiceReply {
  std::uint64_t ticket = 0;
  nlohmann::json reply;
};

/// An update of one user's policy: update_event(report) with "user" added.
struct UserEvent {
  std::string user;
  nlohmann::json event;
};

/// What finish() leaves: the replies to the requests that still waited, and the users whose final
/// checkpoint could not be written ("NAME: why").
struct ServiceFinish {
  std::vector<ServiceReply> replies;
  std::vector<std::string> failed_checkpoints;
};

class Service {
 public:
  /// Loads the shared base (throws std::runtime_error when the policy cannot be loaded, and
  /// std::invalid_argument for options out of range) and starts the loader and saver threads.
  explicit Service(ServiceOptions options);
  /// finish() when not done yet (its failures are swallowed: call finish() to see them).
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  /// Takes one request for `user`; its reply comes from this call's or a later pump(). Never
  /// throws for a request that fails: its reply is an error reply.
  void submit(std::uint64_t ticket, const std::string& user, Request request);
  /// Serves what can be served now: users whose states finished loading, saves done, users let in
  /// when room came, every held user's queue (answers and saves as they come, the turns at the
  /// heads of the queues decided together, up to max_batch in a pass, the first user taken rotating
  /// from pass to pass). Returns the replies made since the last call.
  std::vector<ServiceReply> pump();
  /// The update events since the last call (they are made on the update thread).
  std::vector<UserEvent> take_events();
  /// Blocks until a load, a save, a release or an update finished since the last pump() (or an
  /// event waits), or `timeout` passed.
  void wait(std::chrono::milliseconds timeout);

  /// Users held: in memory or being loaded (not those being released or waiting for room).
  int held_users() const;

  /// Stops taking requests (later ones get `internal`, "the service is stopping"): the ones waiting
  /// for room or still queued are refused the same way, running updates finish, every user gets a
  /// final checkpoint and their log its end record, and their states are closed (unlocked);
  /// take_events() after it gives the last updates' events. Called once; later calls return nothing.
  ServiceFinish finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace grpo::online
