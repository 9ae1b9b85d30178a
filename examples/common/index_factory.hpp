#pragma once
// The descriptor index of the tool, chosen by name at run time. hnswlib's header defines globals that
// are not inline, so one binary may include it in one translation unit only: this library's.
#include <cstddef>
#include <functional>
#include <string>

#include "c2f/core/types.hpp"
#include "c2f/search/any_index.hpp"

namespace c2f::workflow {

/// True when this build has hnswlib (index "hnsw").
bool have_hnsw();

/// "brute_force" (exact, blocked matrix products) or "hnsw" (hnswlib's graph: approximate, for large
/// databases; built with all cores). `threads`: the brute-force index's search threads (0 = all cores).
/// @throws c2f::invalid_argument on another name, or "hnsw" in a build without hnswlib
AnyIndex make_descriptor_index(DescriptorView rows, const std::string& kind, std::size_t threads = 0);

/// make_descriptor_index() of one kind as a workflow::IndexFactory (c2f/pcl/workflow.hpp).
/// @throws c2f::invalid_argument at once on an unknown kind or "hnsw" without hnswlib
std::function<AnyIndex(DescriptorView)> index_factory(const std::string& kind, std::size_t threads = 0);

}  // namespace c2f::workflow
