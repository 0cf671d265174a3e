#pragma once
// Helpers for the torch-level tests: fixture tensors and differences.

#include "test_util.hpp"

#include <grpo/io/tensor_io.hpp>

#include <ATen/ATen.h>
#include <doctest/doctest.h>

#include <string>

namespace grpo::test {

/// max |a - b| over all elements (a and b of the same shape).
inline double max_abs_diff(const at::Tensor& a, const at::Tensor& b) {
  REQUIRE_MESSAGE((a.sizes() == b.sizes()), "shapes differ");
  return (a.to(at::kDouble) - b.to(at::kDouble)).abs().max().item<double>();
}

/// The parity fixture's files.
inline std::string deberta_fixture(const std::string& name) { return fixture("deberta/" + name).string(); }

}  // namespace grpo::test
