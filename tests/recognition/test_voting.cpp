#include <catch2/catch.hpp>

#include "c2f/recognition/voting.hpp"

namespace {
c2f::LnbnnResult candidates(std::initializer_list<std::tuple<std::size_t, std::size_t, double>> c) {
  c2f::LnbnnResult r;
  for (const auto& [surface, object, score] : c) r.candidates.push_back({surface, object, score, 1});
  return r;
}
}  // namespace

TEST_CASE("voting counts surfaces per object and breaks ties by score", "[recognition][voting]") {
  // object 2 has three of the five surfaces, object 1 the single best one.
  const auto r = candidates({{10, 1, -9.0}, {20, 2, -3.0}, {21, 2, -2.0}, {30, 3, -1.5}, {22, 2, -1.0}});
  const auto v = c2f::vote(r);
  REQUIRE(v.size() == 3);
  CHECK(v[0].object == 2);
  CHECK(v[0].votes == 3);
  CHECK(v[0].vote_share == Approx(0.6));
  CHECK(v[0].surfaces == std::vector<std::size_t>{20, 21, 22});
  CHECK(v[0].score == Approx(-6.0));
  CHECK(v[1].object == 1);  // one vote, score -9 beats object 3's -1.5
  CHECK(v[2].object == 3);

  c2f::VotingParams sum;
  sum.rule = c2f::VotingRule::score_sum;
  CHECK(c2f::vote(r, sum).front().object == 1);  // -9 < -6
  sum.max_objects = 1;
  CHECK(c2f::vote(r, sum).size() == 1);
  c2f::VotingParams share;
  share.min_vote_share = 0.5;
  CHECK(c2f::vote(r, share).size() == 1);
}

TEST_CASE("scene synthesis gives each segment one label", "[recognition][voting]") {
  const auto scene = c2f::synthesize_scene({candidates({{1, 4, -2.0}, {2, 4, -1.0}}), c2f::LnbnnResult{}});
  REQUIRE(scene.size() == 2);
  CHECK(scene[0].label == 4);
  CHECK(scene[1].label == c2f::invalid_index);
  CHECK(scene[1].candidates.empty());
}
