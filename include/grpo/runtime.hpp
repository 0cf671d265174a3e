#pragma once
/// \file
/// Process-wide compute settings (torch-free header).

#include <string>

namespace grpo {

/// Sets the number of threads libtorch uses inside one operation. `n <= 0` means one per core.
/// libtorch starts with a single thread on some machines, so grpo's loaders call this once.
void set_num_threads(int n);
/// Threads libtorch currently uses.
int num_threads();
/// Whether libtorch sees a CUDA device.
bool cuda_available();
/// Checks a device string ("cpu", "cuda", "cuda:1") and that it is usable here; throws
/// std::invalid_argument with the reason otherwise.
void check_device(const std::string& device);

}  // namespace grpo
