#pragma once
/// @file
/// Builds the HNSW graph of a trained database once, at training, and stores it in the database
/// (TrainedModels::graphs), so that recognition loads it (c2f::GraphIndex) instead of building it. Target
/// c2f::hnswlib.

#include <cstddef>
#include <functional>
#include <string>
#include <utility>

#include "c2f/hnswlib/hnsw_index.hpp"
#include "c2f/io/database_file.hpp"

namespace c2f {

/// Builds an HNSW graph over the merged rows of every descriptor type of `models` that has surfaces and stores it
/// in models.graphs (replacing what was there). With HnswParams::build_threads = 1 (the default) the same models
/// give the same bytes, so the same database file. `log` (optional) gets one line per graph.
/// @throws c2f::invalid_argument with HnswParams::quantize = false (only the quantized graph is stored)
inline void store_graphs(TrainedModels& models, const HnswParams& params = {},
                         const std::function<void(const std::string&)>& log = {}) {
  models.graphs.clear();
  for (std::size_t type = 0; type <= models.extra_types.size(); ++type) {
    StoredGraph g;
    g.type = type;
    const bool any = models.with_merged_rows(type, [&](DescriptorView rows) {
      g.bytes = HnswIndex(rows, params).save();
      if (log)
        log("graph index of " + (type == 0 ? std::string("the primary descriptors") : models.extra_types[type - 1]) +
            ": " + std::to_string(rows.rows()) + " rows, " + std::to_string(g.bytes.size() >> 10) + " KiB");
    });
    if (any) models.graphs.push_back(std::move(g));
  }
}

}  // namespace c2f
