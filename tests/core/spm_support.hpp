#pragma once
// Shared by test_sentencepiece.cpp and test_tokenizer.cpp (defined in test_sentencepiece_support.cpp):
// a generated training corpus, strings that stress the normalizer and the segmentation, tiny models
// trained once per test process, and whether libsentencepiece can be loaded as the reference.

#include <string>
#include <vector>

namespace grpo::test::spm {

std::vector<std::string> corpus_lines();
std::vector<std::string> odd_strings();
std::string corpus_file();
const std::string& trained_model(const std::string& variant);

/// libsentencepiece is needed for training and as the reference. It cannot be loaded under
/// ASan/TSan (RTLD_DEEPBIND): only there does this return false (with a message); everywhere else a
/// missing module fails the calling test.
bool have_reference();

}  // namespace grpo::test::spm
