#pragma once
/// \file
/// Process-wide compute settings (torch-free header).

#include <string>
#include <vector>

namespace grpo {

/// Sets the number of threads libtorch uses inside one operation. `n <= 0` means OMP_NUM_THREADS
/// when that is set to a positive integer, else one per core. (Two processes that each run one
/// thread per core on the same cores slow each other down far more than twice: libtorch's threads
/// spin while they wait. Give each its share, e.g. OMP_NUM_THREADS=1 for two processes on 2 cores.)
/// libtorch starts with a single thread on some machines, so grpo's loaders call this once.
void set_num_threads(int n);
/// Threads libtorch currently uses.
int num_threads();
/// Which kernels compute the linear layers of the encoder on the CPU.
///  - kOneDnn: oneDNN (inside libtorch), which picks its kernels for the CPU it runs on (AVX-512 here);
///  - kBlas: whatever `libblas.so.3` is (OpenBLAS, or the slow reference BLAS), libtorch's default;
///  - kAuto: oneDNN when libtorch was built with it, else BLAS. The default.
/// Both give the same results to float32 rounding (about 1e-6 relative). Layers whose weights train
/// (full fine-tuning) always use BLAS; frozen layers under an adapter use oneDNN forward and backward.
enum class MatmulKernels { kAuto, kBlas, kOneDnn };
void set_matmul_kernels(MatmulKernels kernels);
/// The kernels in use, resolved: kBlas or kOneDnn, never kAuto.
MatmulKernels matmul_kernels();
/// "auto", "blas", "onednn" -> the enum; throws std::invalid_argument naming the choices otherwise.
MatmulKernels parse_matmul_kernels(const std::string& name);
/// "auto", "blas" or "onednn" (the kernels in use: matmul_kernels_name(matmul_kernels())).
std::string matmul_kernels_name(MatmulKernels kernels);
std::vector<std::string> matmul_kernels_names();

/// How the frozen linear layers' weights are packed for oneDNN (nn::LoraLinearImpl::pack):
///  - kFloat32: exact, the same products as the unpacked layers to float32 rounding. The default.
///  - kBFloat16: the opt-in reduced precision: weights stored in bfloat16 (half the memory and the
///    bytes each product streams), inputs rounded to bfloat16, products accumulated in float32 on
///    oneDNN's AVX-512 BF16 kernels. Probabilities move by about 1e-2 (docs/performance.md).
enum class Precision { kFloat32, kBFloat16 };
/// "float32", "bfloat16" -> the enum; throws std::invalid_argument naming the choices otherwise.
Precision parse_precision(const std::string& name);
/// "float32" or "bfloat16".
std::string precision_name(Precision precision);
std::vector<std::string> precision_names();

/// How the word-embedding table is stored: kFloat16 halves its memory (rows are converted to
/// float32 on lookup; probabilities move by < 1e-3, docs/performance.md), kFloat32 keeps it exact.
enum class EmbeddingStorage { kFloat16, kFloat32 };
/// "float16", "float32" -> the enum; throws std::invalid_argument naming the choices otherwise.
EmbeddingStorage parse_embedding_storage(const std::string& name);
std::string embedding_storage_name(EmbeddingStorage storage);
std::vector<std::string> embedding_storage_names();

/// Keeps the memory that tensors free inside the process for the next tensors, instead of handing it
/// back to the kernel after each large free (glibc's malloc: allocations up to 32 MiB from its heaps,
/// not from mmap of their own, and no trimming of a heap's free top until 1 GiB of it is free; both
/// fixed, where glibc otherwise moves them with what the process has freed so far). An update's four
/// passes allocate and free the same activations over and over; returned pages come back as page
/// faults, which on a virtual machine are expensive: at base size the default learner's update
/// takes 14-23% less, its memory peak no higher (docs/performance.md). Process-wide, so it is the application's
/// choice: grpo's command line and grpo-robot call it at start. The online learner still hands its
/// free pages back once per update (malloc_trim), so the resident size stays flat over a session.
/// Returns false where the C library has no such settings or refuses one of them (the trim setting
/// is made only once the mmap one took: alone it would pin glibc's mmap threshold at 128 KiB, which
/// measured five times slower).
bool keep_freed_memory();

/// Whether libtorch sees a CUDA device.
bool cuda_available();
/// Checks a device string ("cpu", "cuda", "cuda:1") and that it is usable here; throws
/// std::invalid_argument with the reason otherwise.
void check_device(const std::string& device);

}  // namespace grpo
