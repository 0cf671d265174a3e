#include "grpo/runtime.hpp"

#include "detail/enum_names.hpp"

#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <c10/core/Device.h>
#include <torch/cuda.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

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

bool keep_freed_memory() {
#if defined(__GLIBC__)
  constexpr int kLargestFromHeaps = 32 << 20;  // glibc's own ceiling for M_MMAP_THRESHOLD on 64-bit
  constexpr int kTrimAbove = 1 << 30;
  // In this order, and the second only after the first took: setting M_TRIM_THRESHOLD alone also
  // stops glibc from raising its mmap threshold, every large block then an mmap of its own.
  return ::mallopt(M_MMAP_THRESHOLD, kLargestFromHeaps) == 1 && ::mallopt(M_TRIM_THRESHOLD, kTrimAbove) == 1;
#else
  return false;
#endif
}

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

namespace {

using grpo::detail::EnumNames;

const EnumNames<MatmulKernels>& kernels_table() {
  static const EnumNames<MatmulKernels> table = {
      {"auto", MatmulKernels::kAuto}, {"blas", MatmulKernels::kBlas}, {"onednn", MatmulKernels::kOneDnn}};
  return table;
}
const EnumNames<Precision>& precisions_table() {
  static const EnumNames<Precision> table = {{"float32", Precision::kFloat32}, {"bfloat16", Precision::kBFloat16}};
  return table;
}
const EnumNames<EmbeddingStorage>& embeddings_table() {
  static const EnumNames<EmbeddingStorage> table = {{"float16", EmbeddingStorage::kFloat16},
                                                    {"float32", EmbeddingStorage::kFloat32}};
  return table;
}

template <class E>
E parse_in(const EnumNames<E>& table, const std::string& name, const char* what) {
  return grpo::detail::parse_named(table, name, what, "use");
}

}  // namespace

MatmulKernels parse_matmul_kernels(const std::string& name) { return parse_in(kernels_table(), name, "matmul kernels"); }
std::string matmul_kernels_name(MatmulKernels kernels) { return grpo::detail::name_of(kernels_table(), kernels); }
std::vector<std::string> matmul_kernels_names() { return grpo::detail::names_of(kernels_table()); }

Precision parse_precision(const std::string& name) { return parse_in(precisions_table(), name, "precision"); }
std::string precision_name(Precision precision) { return grpo::detail::name_of(precisions_table(), precision); }
std::vector<std::string> precision_names() { return grpo::detail::names_of(precisions_table()); }

EmbeddingStorage parse_embedding_storage(const std::string& name) {
  return parse_in(embeddings_table(), name, "embedding storage");
}
std::string embedding_storage_name(EmbeddingStorage storage) { return grpo::detail::name_of(embeddings_table(), storage); }
std::vector<std::string> embedding_storage_names() { return grpo::detail::names_of(embeddings_table()); }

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
