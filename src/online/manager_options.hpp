#pragma once
// Private, torch-free: the checks of OnlineOptions and what follows from them.

#include "grpo/online/emotion_manager.hpp"

#include <cstddef>

namespace grpo::online::detail {

/// Throws std::invalid_argument "online: ..." naming the first option out of its range.
void check_options(const OnlineOptions& o);

/// The most answered turns one update takes (max_batch_turns, or 4 x batch_turns when 0).
std::size_t max_batch_turns(const OnlineOptions& o);

}  // namespace grpo::online::detail
