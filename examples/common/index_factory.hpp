#pragma once
// The descriptor index of the tool, chosen by name at run time. hnswlib's header defines globals that
// are not inline, so one binary may include it in one translation unit only: this library's.
#include <cstddef>
#include <functional>
#include <string>

#include "c2f/core/types.hpp"
#include "c2f/io/database_file.hpp"
#include "c2f/search/any_index.hpp"

namespace c2f::workflow {

/// True when this build has hnswlib (index "hnsw").
bool have_hnsw();

/// "brute_force" (exact, blocked matrix products) or "hnsw" (hnswlib's graph: approximate, for large
/// databases; built with all cores). `threads`: the brute-force index's search threads (0 = all cores).
/// @throws c2f::invalid_argument on another name, or "hnsw" in a build without hnswlib
AnyIndex make_descriptor_index(DescriptorView rows, const std::string& kind, std::size_t threads = 0);

/// make_descriptor_index() of one kind as a workflow::IndexFactory (c2f/pcl/workflow.hpp); "auto": an empty
/// factory, the database's own choice (its stored graph, else brute force).
/// @throws c2f::invalid_argument at once on an unknown kind or "hnsw" without hnswlib
std::function<AnyIndex(DescriptorView)> index_factory(const std::string& kind, std::size_t threads = 0);

/// Primary descriptors (rows of the merged index) of trained models.
std::size_t primary_rows(const TrainedModels& models);
/// `c2f train --index auto` stores a graph from this many primary rows on: in lnbnn_scaling the graph and
/// brute force cost the same at 3.7k rows and the graph is 7x faster at 37k (docs/benchmarks.md).
inline constexpr std::size_t kAutoGraphRows = 20000;
/// Stores the graph index in the models (c2f::store_graphs, one build thread) for `kind` "hnsw", or "auto" with
/// at least kAutoGraphRows primary rows and hnswlib in the build; "none" (and auto below it) stores none.
/// Returns whether it stored one. @throws c2f::invalid_argument on another kind, or "hnsw" without hnswlib
bool store_graph_index(TrainedModels& models, const std::string& kind,
                       const std::function<void(const std::string&)>& log = {});

}  // namespace c2f::workflow
