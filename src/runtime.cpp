#include "grpo/runtime.hpp"

#include <ATen/Parallel.h>
#include <c10/core/Device.h>
#include <torch/cuda.h>

#include <stdexcept>
#include <thread>

namespace grpo {

void set_num_threads(int n) {
  if (n <= 0) n = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  at::set_num_threads(n);
}

int num_threads() { return at::get_num_threads(); }

bool cuda_available() { return torch::cuda::is_available(); }

void check_device(const std::string& device) {
  c10::Device parsed(c10::kCPU);
  try {
    parsed = c10::Device(device);
  } catch (const std::exception&) {
    throw std::invalid_argument("unknown device '" + device + "' (use cpu, cuda or cuda:N)");
  }
  if (parsed.is_cpu()) return;
  if (!parsed.is_cuda()) throw std::invalid_argument("device '" + device + "' is not supported (use cpu or cuda)");
  if (!torch::cuda::is_available())
    throw std::invalid_argument("device '" + device + "' requested but libtorch sees no CUDA device on this machine");
  if (parsed.has_index() && parsed.index() >= static_cast<int>(torch::cuda::device_count()))
    throw std::invalid_argument("device '" + device + "' requested but only " +
                                std::to_string(torch::cuda::device_count()) + " CUDA device(s) exist");
}

}  // namespace grpo
