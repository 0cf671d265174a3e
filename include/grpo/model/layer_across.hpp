#pragma once
/// \file
/// One encoder layer for several users at once (torch-level API): users whose copies of the layer
/// share every frozen weight (one base model; LoRA adapters of their own) run the frozen products
/// once over all their rows, and only their adapters' branches and their attention over their own.
/// What S-LoRA and Punica do for serving many adapters on one base, for the online loop's
/// decisions across users (grpo::online::decide_across).
///
/// Example (two users' packed rows of one layer, each with its own batch's context):
///
///     std::vector<grpo::model::LayerSegment> segments = {{0, 12, &packing_a, &ctx_a}, {12, 9, &packing_b, &ctx_b}};
///     auto y = grpo::model::forward_layer_across({layer_a, layer_b}, 10, x, segments);  // x [21, H] -> [21, H]

#include "grpo/model/deberta.hpp"

#include <vector>

namespace grpo::model {

/// One user's part of a pass across users.
struct LayerSegment {
  std::int64_t begin = 0;                  ///< its first row of the packed input [T, H]
  std::int64_t count = 0;                  ///< its rows: its batch's real tokens
  const TokenPacking* packing = nullptr;   ///< how its rows unpack into its own batch [B_u, L_u]
  const AttentionContext* ctx = nullptr;   ///< of that batch: its mask, its relative projections
};

/// Whether layers `a` and `b` compute the same frozen products: every linear layer's base weight
/// and bias (nn::LoraLinearImpl::shares_base_with) and both LayerNorms' tensors are the same
/// storage. Adapters may differ.
bool shares_frozen_weights(DebertaLayerImpl& a, DebertaLayerImpl& b);

/// Layer `layer_index` over several users' rows: `copies[u]` is user u's copy of the layer and
/// `segments[u]` its rows of x [T, H] (in order, together every row once). Each projection's frozen
/// product and the feed-forward layers run once over all T rows, each user's adapter branches and
/// attention over its own rows: the same values as copies[u]->forward_packed on its rows (to
/// float32 rounding). For decisions: throws std::logic_error while gradients are enabled, and
/// std::invalid_argument when the copies do not share their frozen weights (shares_frozen_weights)
/// or the segments do not cover x.
torch::Tensor forward_layer_across(const std::vector<DebertaLayer>& copies, std::int64_t layer_index,
                                   const torch::Tensor& x, const std::vector<LayerSegment>& segments);

}  // namespace grpo::model
