#include "grpo/runtime.hpp"

#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <c10/core/Device.h>
#include <torch/cuda.h>

#include <atomic>
#include <cstdlib>
#include <stdexcept>
#include <thread>

namespace grpo {

namespace {
// OMP_NUM_THREADS as a positive integer, or 0 when it is unset or not one.
int omp_num_threads_env() {
  const char* v = std::getenv("OMP_NUM_THREADS");
  if (v == nullptr || *v == '\0') return 0;
  char* end = nullptr;
  const long n = std::strtol(v, &end, 10);
  return *end == '\0' && n > 0 && n <= 4096 ? static_cast<int>(n) : 0;
}
}  // namespace

void set_num_threads(int n) {
  if (n <= 0) n = omp_num_threads_env();
  if (n <= 0) n = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  at::set_num_threads(n);
}

int num_threads() { return at::get_num_threads(); }

namespace {
std::atomic<MatmulKernels> g_kernels{MatmulKernels::kAuto};

MatmulKernels resolve(MatmulKernels k) {
  if (k == MatmulKernels::kAuto) return at::hasMKLDNN() ? MatmulKernels::kOneDnn : MatmulKernels::kBlas;
  return k;
}
}  // namespace

void set_matmul_kernels(MatmulKernels kernels) {
  if (kernels == MatmulKernels::kOneDnn && !at::hasMKLDNN())
    throw std::invalid_argument("matmul kernels 'onednn' requested but this libtorch was built without oneDNN");
  g_kernels = kernels;
}

MatmulKernels matmul_kernels() { return resolve(g_kernels.load()); }

MatmulKernels parse_matmul_kernels(const std::string& name) {
  if (name == "auto") return MatmulKernels::kAuto;
  if (name == "blas") return MatmulKernels::kBlas;
  if (name == "onednn") return MatmulKernels::kOneDnn;
  throw std::invalid_argument("unknown matmul kernels '" + name + "' (use auto, blas or onednn)");
}

std::string matmul_kernels_name(MatmulKernels kernels) {
  return kernels == MatmulKernels::kAuto ? "auto" : kernels == MatmulKernels::kOneDnn ? "onednn" : "blas";
}

std::vector<std::string> matmul_kernels_names() { return {"auto", "onednn", "blas"}; }

Precision parse_precision(const std::string& name) {
  if (name == "float32") return Precision::kFloat32;
  if (name == "bfloat16") return Precision::kBFloat16;
  throw std::invalid_argument("unknown precision '" + name + "' (use float32 or bfloat16)");
}

std::string precision_name(Precision precision) { return precision == Precision::kBFloat16 ? "bfloat16" : "float32"; }

std::vector<std::string> precision_names() { return {"float32", "bfloat16"}; }

EmbeddingStorage parse_embedding_storage(const std::string& name) {
  if (name == "float16") return EmbeddingStorage::kFloat16;
  if (name == "float32") return EmbeddingStorage::kFloat32;
  throw std::invalid_argument("unknown embedding storage '" + name + "' (use float16 or float32)");
}

std::string embedding_storage_name(EmbeddingStorage storage) {
  return storage == EmbeddingStorage::kFloat16 ? "float16" : "float32";
}

std::vector<std::string> embedding_storage_names() { return {"float16", "float32"}; }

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
