#pragma once
/// @file
/// Umbrella header of the c2f core (Eigen and nanoflann only; adapters are included separately).

#include "c2f/core/descriptors.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/traits.hpp"
#include "c2f/core/types.hpp"
#include "c2f/recognition/voting.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/feature_database.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/kdtree_index.hpp"
#include "c2f/search/lnbnn.hpp"
#include "c2f/search/nbnn.hpp"
