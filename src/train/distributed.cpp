#include "grpo/train/distributed.hpp"

#ifndef USE_C10D_GLOO
#define USE_C10D_GLOO 1  // ProcessGroupGloo.hpp is empty without it; libtorch as Debian ships it is built with Gloo
#endif
#include "detail/text_util.hpp"

#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <ATen/ATen.h>
#include <c10/util/Exception.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/csrc/autograd/function.h>
#include <torch/csrc/autograd/utils/lambda_post_hook.h>
#include <torch/csrc/autograd/variable.h>

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

namespace grpo::train {
namespace {

using Clock = std::chrono::steady_clock;

using grpo::detail::first_line;

// What an exception from c10d or Gloo says: its first line, without libtorch's backtrace or Gloo's
// "[file.cc:line] " prefix.
std::string reason(const std::exception& e) {
  const auto* c = dynamic_cast<const c10::Error*>(&e);
  auto line = first_line(c != nullptr ? c->what_without_backtrace() : e.what());
  if (!line.empty() && line.front() == '[') {
    const auto close = line.find("] ");
    if (close != std::string::npos && line.find(':') < close) line = line.substr(close + 2);
  }
  return line;
}

// The local address a connection to `host` leaves from (a UDP connect sends nothing): the
// interface the other ranks can reach this one on. Debian maps the host name to 127.0.1.1, so the
// host name itself is no good for more than one host.
std::string local_address_toward(const std::string& host) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* found = nullptr;
  if (const int rc = ::getaddrinfo(host.c_str(), "9", &hints, &found); rc != 0)
    throw std::runtime_error("cannot resolve the master address '" + host + "': " + ::gai_strerror(rc));
  std::unique_ptr<addrinfo, decltype(&::freeaddrinfo)> guard(found, &::freeaddrinfo);
  const int fd = ::socket(found->ai_family, SOCK_DGRAM, 0);
  if (fd < 0) throw std::runtime_error("cannot open a socket to find the route to " + host);
  sockaddr_storage local{};
  socklen_t length = sizeof(local);
  const bool ok = ::connect(fd, found->ai_addr, found->ai_addrlen) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &length) == 0;
  ::close(fd);
  if (!ok) throw std::runtime_error("no route from this host to the master address " + host);
  char text[INET6_ADDRSTRLEN] = {};
  const void* where = local.ss_family == AF_INET6
                          ? static_cast<const void*>(&reinterpret_cast<const sockaddr_in6*>(&local)->sin6_addr)
                          : static_cast<const void*>(&reinterpret_cast<const sockaddr_in*>(&local)->sin_addr);
  ::inet_ntop(local.ss_family, where, text, sizeof(text));
  return text;
}

std::string seconds_text(double s) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", s);
  return text;
}

long parse_env_integer(const char* name, const char* value, long lo, long hi) {
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(value, &end, 10);
  if (end == value || *end != '\0' || errno != 0 || v < lo || v > hi)
    throw std::invalid_argument(std::string("environment variable ") + name + "='" + value + "' is not an integer in [" +
                                std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

}  // namespace

void validate(const ProcessGroupOptions& o) {
  if (o.world_size < 1) throw std::invalid_argument("world size must be at least 1, not " + std::to_string(o.world_size));
  if (o.rank < 0 || o.rank >= o.world_size)
    throw std::invalid_argument("rank " + std::to_string(o.rank) + " is outside a world of " +
                                std::to_string(o.world_size) + " (0.." + std::to_string(o.world_size - 1) + ")");
  if (o.master_port < 1 || o.master_port > 65535)
    throw std::invalid_argument("master port " + std::to_string(o.master_port) + " is outside 1..65535");
  if (o.master_addr.empty()) throw std::invalid_argument("the master address is empty");
  if (!(o.timeout_seconds > 0)) throw std::invalid_argument("the timeout must be positive");
  if (o.bucket_bytes < 1) throw std::invalid_argument("the bucket size must be positive");
}

std::optional<ProcessGroupOptions> process_group_from_environment(const ProcessGroupOptions& defaults) {
  const char* world = std::getenv("WORLD_SIZE");
  if (world == nullptr) return std::nullopt;
  auto o = defaults;
  o.world_size = static_cast<int>(parse_env_integer("WORLD_SIZE", world, 1, 1 << 20));
  if (const char* v = std::getenv("RANK")) o.rank = static_cast<int>(parse_env_integer("RANK", v, 0, o.world_size - 1));
  if (const char* v = std::getenv("MASTER_ADDR"); v != nullptr && *v != '\0') o.master_addr = v;
  if (const char* v = std::getenv("MASTER_PORT")) o.master_port = static_cast<int>(parse_env_integer("MASTER_PORT", v, 1, 65535));
  if (const char* v = std::getenv("GLOO_SOCKET_IFNAME"); v != nullptr && *v != '\0') o.interface = v;
  return o;
}

Shard shard_of(std::size_t n, int rank, int world_size) {
  const auto w = static_cast<std::size_t>(world_size), r = static_cast<std::size_t>(rank);
  const auto base = n / w, extra = n % w;  // the first `extra` ranks take one more
  Shard s;
  s.begin = r * base + std::min(r, extra);
  s.end = s.begin + base + (r < extra ? 1 : 0);
  return s;
}

struct ProcessGroup::Impl {
  ProcessGroupOptions options;
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
  std::chrono::milliseconds timeout{0};
  CommunicationStats stats;

  std::vector<at::Tensor> gather_parts(const at::Tensor& rows);

  std::string where() const {
    return "rank " + std::to_string(options.rank) + " of " + std::to_string(options.world_size) + " (master " +
           options.master_addr + ":" + std::to_string(options.master_port) + ")";
  }

  // Runs one collective (`body` launches and waits), counting its time; an error says which.
  template <typename Body>
  void collective(const char* what, std::int64_t bytes, Body&& body) {
    const auto start = Clock::now();
    try {
      body();
    } catch (const std::exception& e) {
      throw std::runtime_error(where() + ": " + what + " failed: " + reason(e) +
                               " (a rank died, was silent for " + seconds_text(options.timeout_seconds) +
                               " s, or called another collective)");
    }
    stats.collectives += 1;
    stats.bytes += bytes;
    stats.seconds += std::chrono::duration<double>(Clock::now() - start).count();
  }
};

ProcessGroup::ProcessGroup(const ProcessGroupOptions& options) : impl_(std::make_unique<Impl>()) {
  validate(options);
  auto& m = *impl_;
  m.options = options;
  m.timeout = std::chrono::milliseconds(static_cast<std::int64_t>(options.timeout_seconds * 1000));
  try {
    c10d::TCPStoreOptions so;
    so.port = static_cast<std::uint16_t>(options.master_port);
    so.isServer = options.rank == 0;
    so.numWorkers = static_cast<std::size_t>(options.world_size);
    so.waitWorkers = true;
    so.timeout = m.timeout;
    m.store = c10::make_intrusive<c10d::TCPStore>(options.master_addr, so);
  } catch (const std::exception& e) {
    throw std::runtime_error(m.where() + ": the rendezvous failed: " + reason(e) +
                             (options.rank == 0 ? " (is the port free?)" : " (is rank 0 running at that address?)"));
  }
  // Two processes started with one rank would wait for the missing one until the timeout: the
  // second of them is told at once.
  if (m.store->add("grpo/joined/rank" + std::to_string(options.rank), 1) > 1)
    throw std::runtime_error(m.where() + ": another process has already joined as rank " + std::to_string(options.rank) +
                             " (every process needs its own --rank)");
  try {
    auto go = c10d::ProcessGroupGloo::Options::create();
    go->timeout = m.timeout;
    go->devices.push_back(options.interface.empty()
                              ? c10d::ProcessGroupGloo::createDeviceForHostname(local_address_toward(options.master_addr))
                              : c10d::ProcessGroupGloo::createDeviceForInterface(options.interface));
    m.group = c10::make_intrusive<c10d::ProcessGroupGloo>(m.store, options.rank, options.world_size, go);
  } catch (const std::exception& e) {
    throw std::runtime_error(m.where() + ": cannot connect to every other rank within " +
                             seconds_text(options.timeout_seconds) + " s: " + reason(e) +
                             " (did a rank stop after joining the rendezvous?)");
  }
}

ProcessGroup::~ProcessGroup() = default;
ProcessGroup::ProcessGroup(ProcessGroup&&) noexcept = default;
ProcessGroup& ProcessGroup::operator=(ProcessGroup&&) noexcept = default;

int ProcessGroup::rank() const { return impl_->options.rank; }
int ProcessGroup::world_size() const { return impl_->options.world_size; }
const ProcessGroupOptions& ProcessGroup::options() const { return impl_->options; }
CommunicationStats ProcessGroup::communication() const { return impl_->stats; }

void ProcessGroup::allreduce_sum(const std::vector<at::Tensor>& tensors) {
  std::int64_t total = 0;
  for (const auto& t : tensors) total += static_cast<std::int64_t>(t.numel() * t.element_size());
  impl_->collective("allreduce", total, [&] {
    std::vector<c10::intrusive_ptr<c10d::Work>> works;
    for (const auto& t : tensors) {
      std::vector<at::Tensor> one{t};
      works.push_back(impl_->group->allreduce(one));
    }
    for (auto& w : works) w->wait(impl_->timeout);
  });
}

double ProcessGroup::allreduce_max(double value) {
  auto t = at::full({1}, value, at::kDouble);
  impl_->collective("allreduce (max)", 8, [&] {
    std::vector<at::Tensor> one{t};
    c10d::AllreduceOptions o;
    o.reduceOp = c10d::ReduceOp::MAX;
    impl_->group->allreduce(one, o)->wait(impl_->timeout);
  });
  return t.item<double>();
}

void ProcessGroup::broadcast(const std::vector<at::Tensor>& tensors, int root) {
  at::NoGradGuard no_grad;
  std::int64_t total = 0;
  for (const auto& t : tensors) total += static_cast<std::int64_t>(t.numel() * t.element_size());
  impl_->collective("broadcast", total, [&] {
    for (const auto& t : tensors) {
      std::vector<at::Tensor> one{t.is_contiguous() ? t : t.contiguous()};
      c10d::BroadcastOptions o;
      o.rootRank = root;
      impl_->group->broadcast(one, o)->wait(impl_->timeout);
      if (!one[0].is_same(t)) const_cast<at::Tensor&>(t).copy_(one[0]);
    }
  });
}

// Every rank's rows [n_r, ...] (n_r may differ), in rank order: the counts first, then the rows
// padded to the largest count. Gloo's allgather, so a rank that has gone fails it at once.
std::vector<at::Tensor> ProcessGroup::Impl::gather_parts(const at::Tensor& rows) {
  const auto world = static_cast<std::size_t>(options.world_size);
  std::vector<at::Tensor> count{at::full({1}, rows.size(0), at::kLong)};
  std::vector<std::vector<at::Tensor>> counts(1);
  for (std::size_t r = 0; r < world; ++r) counts[0].push_back(at::empty({1}, at::kLong));
  group->allgather(counts, count)->wait(timeout);
  std::int64_t most = 0;
  for (const auto& c : counts[0]) most = std::max(most, c.item<std::int64_t>());
  auto shape = rows.sizes().vec();
  shape[0] = most;
  std::vector<at::Tensor> padded{at::zeros(shape, rows.options())};
  padded[0].narrow(0, 0, rows.size(0)).copy_(rows);
  std::vector<std::vector<at::Tensor>> gathered(1);
  for (std::size_t r = 0; r < world; ++r) gathered[0].push_back(at::empty(shape, rows.options()));
  if (most > 0) group->allgather(gathered, padded)->wait(timeout);
  std::vector<at::Tensor> parts;
  for (std::size_t r = 0; r < world; ++r) parts.push_back(gathered[0][r].narrow(0, 0, counts[0][r].item<std::int64_t>()));
  return parts;
}

at::Tensor ProcessGroup::all_gather_rows(const at::Tensor& rows) {
  at::Tensor result;
  impl_->collective("all_gather", static_cast<std::int64_t>(rows.numel() * rows.element_size()),
                    [&] { result = at::cat(impl_->gather_parts(rows)); });
  return result;
}

namespace {

at::Tensor bytes_tensor(const std::string& bytes) {
  auto t = at::empty({static_cast<std::int64_t>(bytes.size())}, at::kByte);
  if (!bytes.empty()) std::memcpy(t.data_ptr<std::uint8_t>(), bytes.data(), bytes.size());
  return t;
}

std::string tensor_bytes(const at::Tensor& t) {
  return std::string(reinterpret_cast<const char*>(t.contiguous().data_ptr<std::uint8_t>()), static_cast<std::size_t>(t.numel()));
}

}  // namespace

std::string ProcessGroup::broadcast_bytes(const std::string& bytes) {
  std::string out;
  impl_->collective("broadcast", static_cast<std::int64_t>(bytes.size()), [&] {
    std::vector<at::Tensor> size{at::full({1}, static_cast<std::int64_t>(is_main() ? bytes.size() : 0), at::kLong)};
    impl_->group->broadcast(size)->wait(impl_->timeout);
    std::vector<at::Tensor> data{is_main() ? bytes_tensor(bytes) : at::empty({size[0].item<std::int64_t>()}, at::kByte)};
    if (data[0].numel() > 0) impl_->group->broadcast(data)->wait(impl_->timeout);
    out = tensor_bytes(data[0]);
  });
  return out;
}

void ProcessGroup::require_same(const std::string& what, const std::string& value) {
  std::vector<std::string> values;
  impl_->collective("comparison", static_cast<std::int64_t>(value.size()), [&] {
    for (const auto& part : impl_->gather_parts(bytes_tensor(value))) values.push_back(tensor_bytes(part));
  });
  std::string differing;
  for (int r = 1; r < world_size(); ++r)
    if (values[static_cast<std::size_t>(r)] != values[0])
      differing += (differing.empty() ? "" : ", ") + std::to_string(r) + " (" + values[static_cast<std::size_t>(r)] + ")";
  if (!differing.empty())
    throw std::runtime_error(impl_->where() + ": the ranks do not agree on " + what + ": rank 0 has " + values[0] +
                             ", rank " + differing);
}

void ProcessGroup::barrier() {
  impl_->collective("barrier", 0, [&] { impl_->group->barrier()->wait(impl_->timeout); });
}

// ---------------------------------------------------------------------------------------------

struct GradientSum::State {
  struct Bucket {
    std::vector<std::size_t> members;  // parameter indices
    std::vector<std::int64_t> offsets;
    at::Tensor flat;
    int pending = 0;                   // members whose gradient has not arrived this pass
    std::vector<bool> arrived;
    c10::intrusive_ptr<c10d::Work> work;
  };
  ProcessGroup::Impl* group = nullptr;
  std::vector<at::Tensor> parameters;
  std::vector<Bucket> buckets;
  std::vector<std::pair<std::size_t, std::size_t>> place;  // parameter -> (bucket, member)
  std::vector<std::shared_ptr<torch::autograd::Node>> accumulators;  // kept alive, as DDP does
  std::vector<std::uintptr_t> hooks;
  bool overlap = false;
  std::size_t next = 0;  // buckets start in index order on every rank (Gloo pairs collectives by order)

  void copy_in(Bucket& b, std::size_t m) {
    const auto& p = parameters[b.members[m]];
    auto slot = b.flat.narrow(0, b.offsets[m], p.numel());
    if (p.grad().defined())
      slot.copy_(p.grad().reshape(-1));
    else
      slot.zero_();
  }

  void launch(Bucket& b) {
    std::vector<at::Tensor> one{b.flat};
    b.work = group->group->allreduce(one);
  }

  // A gradient was accumulated (the backward pass's thread, inside the pass).
  void arrived(std::size_t parameter) {
    const auto [bi, m] = place[parameter];
    auto& b = buckets[bi];
    if (b.arrived[m] || b.work) return;
    at::NoGradGuard no_grad;
    copy_in(b, m);
    b.arrived[m] = true;
    --b.pending;
    // Start every complete bucket whose predecessors have started: the order is the same on every
    // rank even where two ranks' passes complete buckets in another order.
    while (next < buckets.size() && buckets[next].pending == 0) {
      launch(buckets[next++]);
      group->stats.overlapped_buckets += 1;
    }
  }
};

GradientSum::GradientSum(ProcessGroup& group, std::vector<at::Tensor> parameters) : state_(std::make_shared<State>()) {
  auto& st = *state_;
  st.group = group.impl_.get();
  st.parameters = std::move(parameters);
  st.overlap = group.options().overlap_backward;
  st.place.resize(st.parameters.size());
  std::int64_t bytes = 0;
  // Reverse order: the last layers' gradients are ready first.
  for (std::size_t k = st.parameters.size(); k-- > 0;) {
    const auto& p = st.parameters[k];
    const auto size = static_cast<std::int64_t>(p.numel() * p.element_size());
    if (st.buckets.empty() || st.buckets.back().flat.scalar_type() != p.scalar_type() ||
        bytes + size > group.options().bucket_bytes) {
      st.buckets.emplace_back();
      st.buckets.back().flat = at::empty({0}, p.options().requires_grad(false));
      bytes = 0;
    }
    auto& b = st.buckets.back();
    b.offsets.push_back(b.members.empty() ? 0 : b.offsets.back() + st.parameters[b.members.back()].numel());
    b.members.push_back(k);
    st.place[k] = {st.buckets.size() - 1, b.members.size() - 1};
    bytes += size;
  }
  for (auto& b : st.buckets) {
    const auto total = b.offsets.back() + st.parameters[b.members.back()].numel();
    b.flat = at::zeros({total}, b.flat.options());
    b.arrived.assign(b.members.size(), false);
    b.pending = static_cast<int>(b.members.size());
  }
  // Ranks whose buckets differ (another --bucket-mb, other trainable parameters) would sum
  // mismatched buffers: they are told now.
  std::string layout = std::string(st.overlap ? "overlapped" : "after the pass") + ", " + std::to_string(st.buckets.size()) + " buckets of";
  for (const auto& b : st.buckets) layout += " " + std::to_string(b.flat.numel());
  group.require_same("how gradients are summed (--overlap-backward, --bucket-mb, the trainable parameters)", layout);
  if (!st.overlap) return;
  std::weak_ptr<State> weak = state_;
  for (std::size_t k = 0; k < st.parameters.size(); ++k) {
    auto accumulator = torch::autograd::impl::grad_accumulator(st.parameters[k]);
    if (!accumulator) throw std::invalid_argument("GradientSum: parameter " + std::to_string(k) + " is not a leaf that requires a gradient");
    st.hooks.push_back(accumulator->add_post_hook(std::make_unique<torch::autograd::utils::LambdaPostHook>(
        [weak, k](const torch::autograd::variable_list& outputs, const torch::autograd::variable_list&) {
          if (auto s = weak.lock()) s->arrived(k);
          return outputs;
        })));
    st.accumulators.push_back(std::move(accumulator));
  }
}

GradientSum::~GradientSum() {
  for (std::size_t k = 0; k < state_->accumulators.size(); ++k) state_->accumulators[k]->del_post_hook(state_->hooks[k]);
}

void GradientSum::finish() {
  auto& st = *state_;
  std::int64_t total = 0;
  for (const auto& b : st.buckets) total += b.flat.numel() * b.flat.element_size();
  st.group->collective(st.overlap ? "allreduce (overlapped with the backward pass)" : "allreduce", total, [&] {
    at::NoGradGuard no_grad;
    // Buckets the pass did not complete (a parameter without a gradient, a rank without rows, or
    // no overlap at all) start now.
    for (; st.next < st.buckets.size(); ++st.next) {
      auto& b = st.buckets[st.next];
      for (std::size_t m = 0; m < b.members.size(); ++m)
        if (!b.arrived[m]) st.copy_in(b, m);
      st.launch(b);
    }
    for (auto& b : st.buckets) {
      b.work->wait(st.group->timeout);
      for (std::size_t m = 0; m < b.members.size(); ++m) {
        auto& p = st.parameters[b.members[m]];
        auto& g = p.mutable_grad();
        const auto summed = b.flat.narrow(0, b.offsets[m], p.numel()).view_as(p);
        if (g.defined())
          g.copy_(summed);
        else
          g = summed.clone();
      }
    }
  });
  for (auto& b : st.buckets) {
    b.work.reset();
    b.arrived.assign(b.members.size(), false);
    b.pending = static_cast<int>(b.members.size());
  }
  st.next = 0;
}

}  // namespace grpo::train
