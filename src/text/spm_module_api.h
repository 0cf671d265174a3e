/* Private: the C interface of the grpo_spm module (src/text/spm_module.cpp), the only code that links
 * libsentencepiece. grpo_core loads the module with dlopen(RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND)
 * (src/text/spm_library.cpp) and looks these symbols up by name, so that libsentencepiece's bundled
 * protobuf never meets libtorch's in one symbol namespace.
 *
 * Conventions: strings are (pointer, length) pairs and may hold NUL bytes. Functions that produce
 * output write at most `capacity` elements into a caller buffer and return the number of elements
 * the full result has (call again with a larger buffer when it exceeds `capacity`), or a negative
 * GRPO_SPM_E* code after writing a NUL-terminated message (cut to `error_capacity`) into `error`.
 * No C++ exception crosses this interface. */
#ifndef GRPO_TEXT_SPM_MODULE_API_H_
#define GRPO_TEXT_SPM_MODULE_API_H_

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Bumped whenever a signature below changes; the loader refuses a module with another version. */
#define GRPO_SPM_API_VERSION 1

#define GRPO_SPM_OK 0
#define GRPO_SPM_EFAIL (-1)     /* libsentencepiece returned an error status */
#define GRPO_SPM_EINVALID (-2)  /* a null handle or pointer */
#define GRPO_SPM_EINTERNAL (-3) /* an exception inside the module */

typedef struct grpo_spm_processor grpo_spm_processor;

/* Returns GRPO_SPM_API_VERSION of the module. */
typedef int (*grpo_spm_api_version_fn)(void);

/* SentencePieceTrainer::Train(args), args as on the spm_train command line:
 * "--input=a.txt --model_prefix=m --vocab_size=300". Returns GRPO_SPM_OK or a negative code. */
typedef int (*grpo_spm_train_fn)(const char* args, char* error, size_t error_capacity);
/* SentencePieceTrainer::Train(kwargs) from `count` key/value pairs (keys without "--"); values may
 * hold spaces. If `set_seed` is non-zero, SetRandomGeneratorSeed(seed) is called first. */
typedef int (*grpo_spm_train_kwargs_fn)(const char* const* keys, const char* const* values, size_t count,
                                        int set_seed, unsigned int seed, char* error, size_t error_capacity);

/* Loads a model file; NULL on failure (with the message in `error`). */
typedef grpo_spm_processor* (*grpo_spm_load_fn)(const char* path, char* error, size_t error_capacity);
typedef void (*grpo_spm_free_fn)(grpo_spm_processor* processor);
/* GetPieceSize(), or a negative code. */
typedef int (*grpo_spm_piece_size_fn)(const grpo_spm_processor* processor);

/* EncodeAsIds: writes ids; returns their count. */
typedef long long (*grpo_spm_encode_fn)(const grpo_spm_processor* processor, const char* text, size_t text_size,
                                        int* ids, size_t capacity, char* error, size_t error_capacity);
/* EncodeAsPieces: writes each piece as a 4-byte little-endian length then its bytes; returns the
 * byte count of the whole result. */
typedef long long (*grpo_spm_encode_pieces_fn)(const grpo_spm_processor* processor, const char* text,
                                               size_t text_size, char* out, size_t capacity, char* error,
                                               size_t error_capacity);
/* The normalized text, rebuilt from the encoded pieces (0.1.97 has no public normalizer): the
 * pieces' concatenation, with each byte-fallback piece <0xXX> turned back into its byte. Returns
 * its byte count. */
typedef long long (*grpo_spm_normalize_fn)(const grpo_spm_processor* processor, const char* text, size_t text_size,
                                           char* out, size_t capacity, char* error, size_t error_capacity);
/* DecodeIds: writes the text; returns its byte count. */
typedef long long (*grpo_spm_decode_fn)(const grpo_spm_processor* processor, const int* ids, size_t count,
                                        char* out, size_t capacity, char* error, size_t error_capacity);

#ifdef __cplusplus
}
#endif

#endif /* GRPO_TEXT_SPM_MODULE_API_H_ */
