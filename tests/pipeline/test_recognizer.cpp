// The whole Recognizer on synthetic scenes with exact ground truth: 3 objects, 50% clutter, 40% occlusion.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <thread>

#include "../examples/common/synthetic_scene.hpp"
#include "c2f/c2f.hpp"

using namespace c2f;

namespace {
Recognizer<BruteForceIndex> make_recognizer(const examples::SyntheticSceneWorld& world, RecognizerParams p = {}) {
  FeatureDatabaseBuilder b;
  world.train(b);
  return Recognizer<BruteForceIndex>(b.build<BruteForceIndex>(), world.dense_models(), p);
}
}  // namespace

TEST_CASE("the recognizer finds 3 of 3 objects with 50% clutter and 40% occlusion", "[pipeline]") {
  examples::SyntheticSceneParams sp;  // defaults: 3 objects, clutter 0.5, occlusion 0.4
  REQUIRE(sp.clutter == 0.5);
  REQUIRE(sp.occlusion == 0.4);
  const examples::SyntheticSceneWorld world(sp);
  const auto rec = make_recognizer(world);
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const examples::SyntheticScene sc = world.scene({0, 1, 2}, seed);
    REQUIRE(sc.segments.size() > 3);  // clutter segments too
    std::size_t events = 0;
    const std::vector<Detection> dets = rec.recognize(sc.segments, [&](const RecognitionEvent&) { ++events; });
    INFO("scene seed " << seed);
    CHECK(events > 0);
    REQUIRE(dets.size() == 3);  // no false positive on the clutter
    std::vector<int> found(3, 0);
    for (const Detection& d : dets) {
      REQUIRE(d.object < 3);
      ++found[d.object];
      const PoseError e = pose_error(d.T_scene_model, sc.T_scene_model[d.object]);
      INFO(d.name << " error " << e.translation * 1000 << " mm " << e.rotation * 180 / M_PI << " deg");
      CHECK(e.translation < 0.005);
      CHECK(e.rotation * 180 / M_PI < 2.0);
      CHECK(d.score >= rec.params().min_score);
      CHECK(d.score <= 1.0);
      CHECK(d.segments == std::vector<std::size_t>{d.object});  // segment i shows object i
      CHECK(d.stats.matches >= d.stats.group_size);
      CHECK(d.stats.group_size >= d.stats.ransac_inliers);
      CHECK(d.stats.icp_converged);
      CHECK(d.name == world.models()[d.object].name);
    }
    CHECK(found == std::vector<int>{1, 1, 1});
  }
}

TEST_CASE("the recognizer gives bit-identical poses with 1 and 2 threads", "[pipeline][determinism]") {
  const examples::SyntheticSceneWorld world;
  RecognizerParams p1;
  p1.num_threads = 1;
  RecognizerParams p2;
  p2.num_threads = 2;
  const auto r1 = make_recognizer(world, p1);
  const auto r2 = make_recognizer(world, p2);
  const examples::SyntheticScene sc = world.scene({2, 0, 1}, 9);
  const auto a = r1.recognize(sc.segments);
  const auto b = r2.recognize(sc.segments);
  REQUIRE(a.size() == b.size());
  REQUIRE_FALSE(a.empty());
  for (std::size_t i = 0; i < a.size(); ++i) {
    CHECK(a[i].object == b[i].object);
    CHECK(a[i].T_scene_model == b[i].T_scene_model);
    CHECK(a[i].score == b[i].score);
  }
  // one segment alone runs the inner stages threaded: still the same poses
  const std::vector<SceneSegment> one{sc.segments[0]};
  const auto c = r1.recognize(one), d = r2.recognize(one);
  REQUIRE(c.size() == 1);
  REQUIRE(d.size() == 1);
  CHECK(c[0].T_scene_model == d[0].T_scene_model);
}

TEST_CASE("the recognizer handles degenerate scenes and rejects bad input", "[pipeline][errors]") {
  const examples::SyntheticSceneWorld world;
  const auto rec = make_recognizer(world);
  examples::SyntheticScene sc = world.scene({0}, 3);
  // only clutter: nothing is found
  const std::vector<SceneSegment> clutter(sc.segments.begin() + 1, sc.segments.end());
  CHECK(rec.recognize(clutter).empty());
  // a segment without keypoints, an empty segment, and no segments at all
  SceneSegment no_keys = sc.segments[0];
  no_keys.keypoints.resize(3, 0);
  no_keys.descriptors.resize(0, 64);
  CHECK(rec.recognize({no_keys, SceneSegment{}}).empty());
  CHECK(rec.recognize({}).empty());
  // collinear keypoints (every keypoint on one line): no pose, no NaN
  SceneSegment line = sc.segments[0];
  for (Eigen::Index i = 0; i < line.keypoints.cols(); ++i)
    line.keypoints.col(i) = Eigen::Vector3f(0.001f * float(i), 0, 1);
  for (const Detection& d : rec.recognize({line})) CHECK(d.T_scene_model.allFinite());
  SceneSegment wrong_dim = sc.segments[0];
  wrong_dim.descriptors.conservativeResize(Eigen::NoChange, 10);
  CHECK_THROWS_WITH(rec.recognize({wrong_dim}), Catch::Contains("dimension 10"));
  SceneSegment nan = sc.segments[0];
  nan.descriptors(0, 0) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(rec.recognize({nan}), Catch::Contains("NaN"));
  SceneSegment mismatch = sc.segments[0];
  mismatch.normals.conservativeResize(3, 5);
  CHECK_THROWS_AS(rec.recognize({mismatch}), c2f::invalid_argument);

  FeatureDatabaseBuilder b;
  world.train(b);
  auto models = world.dense_models();
  models[1] = PointNormalCloud{};
  CHECK_THROWS_WITH(Recognizer<BruteForceIndex>(b.build<BruteForceIndex>(), models), Catch::Contains("is empty"));
  FeatureDatabaseBuilder b2;
  world.train(b2);
  models.pop_back();
  CHECK_THROWS_WITH(Recognizer<BruteForceIndex>(b2.build<BruteForceIndex>(), models), Catch::Contains("objects"));
  RecognizerParams bad;
  bad.revolution.keypoint_distance = 0.f;
  FeatureDatabaseBuilder b4;
  world.train(b4);
  CHECK_THROWS_WITH(Recognizer<BruteForceIndex>(b4.build<BruteForceIndex>(), world.dense_models(), bad),
                    Catch::Contains("keypoint_distance"));
  // without dense models the database keypoints (with normals) serve as models
  FeatureDatabaseBuilder b3;
  world.train(b3);
  const Recognizer<BruteForceIndex> sparse(b3.build<BruteForceIndex>());
  CHECK(sparse.model(0).size() == world.params().model_keypoints);
}

TEST_CASE("the colour check drops a detection whose print contradicts the segment's, and passes a plain one",
          "[pipeline][colour]") {
  const examples::SyntheticSceneWorld world;
  auto rec = make_recognizer(world);
  const examples::SyntheticScene sc = world.scene({0}, 3);
  REQUIRE(sc.objects.front() == 0);
  // stripes across the model (object frame): red where sin > 0, green elsewhere
  auto print = [](const Eigen::Vector3f& q, bool inverted) -> Eigen::Vector3f {
    const bool red = (std::sin(60.f * q.x()) > 0.f) != inverted;
    return red ? Eigen::Vector3f(0.8f, 0.2f, 0.2f) : Eigen::Vector3f(0.2f, 0.8f, 0.2f);
  };
  const Eigen::Matrix3Xf& mp = rec.model(0).points();
  Eigen::Matrix3Xf model_rgb(3, mp.cols());
  for (Eigen::Index i = 0; i < mp.cols(); ++i) model_rgb.col(i) = print(mp.col(i), false);
  rec.set_model_colours(0, model_rgb);
  const Eigen::Matrix4f T_back = inverse_pose(sc.T_scene_model[0]);
  auto coloured = [&](int how) {  // 0: the same print, 1: the print inverted, 2: plain
    std::vector<SceneSegment> segs = sc.segments;
    SceneSegment& s = segs[0];
    s.colours.resize(3, s.points.cols());
    for (Eigen::Index i = 0; i < s.points.cols(); ++i) {
      const Eigen::Vector3f q = T_back.topLeftCorner<3, 3>() * s.points.col(i) + T_back.topRightCorner<3, 1>();
      s.colours.col(i) = how == 2 ? Eigen::Vector3f(0.5f, 0.5f, 0.5f) : print(q, how == 1);
    }
    return segs;
  };
  auto found = [&](const std::vector<Detection>& ds) {
    for (const Detection& d : ds)
      if (d.object == 0) return &d;
    return static_cast<const Detection*>(nullptr);
  };
  const auto same = rec.recognize(coloured(0));
  REQUIRE(found(same));
  CHECK(found(same)->stats.colour_correlation > 0.8);
  const auto inverted = rec.recognize(coloured(1));
  CHECK_FALSE(found(inverted));
  const auto plain = rec.recognize(coloured(2));
  REQUIRE(found(plain));
  CHECK(std::isnan(found(plain)->stats.colour_correlation));
  // the check off: the inverted print passes
  RecognizerParams off;
  off.colour_veto = -1.0;
  auto rec_off = make_recognizer(world, off);
  rec_off.set_model_colours(0, model_rgb);
  REQUIRE(found(rec_off.recognize(coloured(1))));
  CHECK(found(rec_off.recognize(coloured(1)))->stats.colour_correlation < -0.8);
  // bad colours are refused
  CHECK_THROWS_WITH(rec.set_model_colours(0, model_rgb.leftCols(3)), Catch::Contains("3 colours"));
  CHECK_THROWS_WITH(rec.set_model_colours(7, model_rgb), Catch::Contains("object 7"));
  CHECK_THROWS_WITH(rec.set_model_colours(0, Eigen::Matrix3Xf(model_rgb * 2.f)), Catch::Contains("[0, 1]"));
  std::vector<SceneSegment> bad = coloured(0);
  bad[0].colours.conservativeResize(3, 4);
  CHECK_THROWS_WITH(rec.recognize(bad), Catch::Contains("4 colours"));
  bad[0].colours = Eigen::Matrix3Xf::Constant(3, bad[0].points.cols(), 2.f);
  CHECK_THROWS_WITH(rec.recognize(bad), Catch::Contains("outside [0, 1]"));
  RecognizerParams wrong;
  wrong.colour_veto = 2.0;
  CHECK_THROWS_WITH(make_recognizer(world, wrong), Catch::Contains("colour_veto"));
}

TEST_CASE("recognize is const and gives the same detections when called from two threads at once",
          "[pipeline][threads]") {
  const examples::SyntheticSceneWorld world;
  RecognizerParams p;
  p.num_threads = 1;
  const auto rec = make_recognizer(world, p);
  const examples::SyntheticScene s1 = world.scene({0, 1, 2}, 21), s2 = world.scene({2, 1}, 22);
  const auto ref1 = rec.recognize(s1.segments), ref2 = rec.recognize(s2.segments);
  std::vector<Detection> a, b;
  std::thread t1([&] { a = rec.recognize(s1.segments); });
  std::thread t2([&] { b = rec.recognize(s2.segments); });
  t1.join();
  t2.join();
  REQUIRE(a.size() == ref1.size());
  REQUIRE(b.size() == ref2.size());
  for (std::size_t i = 0; i < a.size(); ++i) CHECK(a[i].T_scene_model == ref1[i].T_scene_model);
  for (std::size_t i = 0; i < b.size(); ++i) CHECK(b[i].T_scene_model == ref2[i].T_scene_model);
}

TEST_CASE("extra descriptor types: candidates of either type are tried, correspondences pooled", "[pipeline][extra]") {
  const examples::SyntheticSceneWorld world;  // 3 objects
  const examples::SyntheticScene sc = world.scene({0, 1, 2}, 3);
  auto copy_db = [&]() {
    FeatureDatabaseBuilder b;
    world.train(b);
    return b.build<BruteForceIndex>();
  };
  auto found = [&](const std::vector<Detection>& dets) {
    std::vector<int> f(3, 0);
    for (const Detection& d : dets)
      if (pose_error(d.T_scene_model, sc.T_scene_model[d.object]).translation < 0.005) ++f[d.object];
    return f;
  };
  Recognizer<BruteForceIndex> primary_only = make_recognizer(world);
  Recognizer<BruteForceIndex> both = make_recognizer(world);
  REQUIRE(both.add_descriptor_type(copy_db()) == 0);  // a second type that describes the same keypoints
  CHECK(both.num_extra_types() == 1);

  SECTION("a type that repeats the primary finds the same objects from twice the correspondences") {
    std::vector<SceneSegment> segs = sc.segments;
    for (auto& s : segs) s.extra = {SegmentFeatures{s.keypoints, s.descriptors}};
    const std::vector<Detection> a = primary_only.recognize(sc.segments), b = both.recognize(segs);
    CHECK(found(a) == std::vector<int>{1, 1, 1});
    CHECK(found(b) == std::vector<int>{1, 1, 1});
    for (const Detection& d : b) {
      CHECK(d.stats.extra_matches > 0);
      CHECK(d.stats.matches == 2 * d.stats.extra_matches);
    }
  }
  SECTION("where the primary descriptors say nothing, the extra type's candidates are still found") {
    std::vector<SceneSegment> blind = sc.segments;
    c2f::detail::SplitMix64 rng(9);
    for (std::size_t i = 0; i < blind.size(); ++i) {
      blind[i].extra = {SegmentFeatures{blind[i].keypoints, blind[i].descriptors}};
      if (i == 1)  // object 1's segment: primary descriptors replaced by noise
        for (Eigen::Index k = 0; k < blind[i].descriptors.size(); ++k)
          blind[i].descriptors.data()[k] = float(rng.uniform() * 2 - 1);
    }
    std::vector<SceneSegment> blind_primary = blind;
    for (auto& s : blind_primary) s.extra.clear();
    const std::vector<int> a = found(primary_only.recognize(blind_primary)), b = found(both.recognize(blind));
    CHECK(a[1] == 0);                       // the primary alone misses it ...
    CHECK(b == std::vector<int>{1, 1, 1});  // ... with the extra type it is found, and nothing is lost
  }
  SECTION("bad input") {
    FeatureDatabaseBuilder other;
    other.add_object("somebody_else");
    other.add_surface(0, world.models()[0].keypoints,
                      DescriptorMatrix(DescriptorMatrix::Ones(world.models()[0].keypoints.cols(), 8)));
    CHECK_THROWS_WITH(both.add_descriptor_type(other.build<BruteForceIndex>()), Catch::Contains("objects"));
    std::vector<SceneSegment> segs = sc.segments;
    segs[0].extra = {SegmentFeatures{segs[0].keypoints, DescriptorMatrix::Zero(segs[0].keypoints.cols(), 5)}};
    CHECK_THROWS_WITH(both.recognize(segs), Catch::Contains("dimension 5"));
    segs[0].extra = {SegmentFeatures{}, SegmentFeatures{}};
    CHECK_THROWS_WITH(both.recognize(segs), Catch::Contains("2 extra descriptor types"));
    CHECK_THROWS_WITH(primary_only.recognize(segs), Catch::Contains("has 0"));
  }
}

TEST_CASE("the explanation records every segment's candidates and where each hypothesis ended", "[pipeline][explain]") {
  const examples::SyntheticSceneWorld world;
  const auto rec = make_recognizer(world);
  const examples::SyntheticScene sc = world.scene({0, 1, 2}, 3);
  RecognitionExplanation why;
  const std::vector<Detection> dets = rec.recognize(sc.segments, {}, nullptr, &why);
  REQUIRE(dets.size() == 3);
  CHECK(why.segments.size() == sc.segments.size());
  for (const SegmentRecord& s : why.segments) {
    CHECK(s.points == std::size_t(sc.segments[s.segment].points.cols()));
    CHECK(s.candidates.size() <= rec.params().voting.max_objects);
    for (const CandidateRecord& c : s.candidates) CHECK(c.min_matches == rec.params().matching.min_matches);
  }
  // each detection names its own record, which says "detected" with the detection's score and pose
  std::size_t detected = 0;
  for (const HypothesisRecord& h : why.hypotheses) detected += h.stage == Stage::detected;
  CHECK(detected == dets.size());
  for (const Detection& d : dets) {
    REQUIRE(d.hypothesis < why.hypotheses.size());
    const HypothesisRecord& h = why.hypotheses[d.hypothesis];
    CHECK(h.stage == Stage::detected);
    CHECK(h.object == d.object);
    CHECK(h.segment == d.segments.front());
    CHECK(h.score == Approx(d.score));
    CHECK(h.T_scene_model.isApprox(d.T_scene_model));
    CHECK(h.ransac_inliers == d.stats.ransac_inliers);
  }
  // every other hypothesis ended somewhere before, with the number that ended it
  for (const HypothesisRecord& h : why.hypotheses)
    if (h.stage != Stage::detected) CHECK(!h.reason.empty());
  CHECK(explanation_text(why).find("detected") != std::string::npos);
  // a verifier bar nothing reaches: every hypothesis that RANSAC kept ends at the score, and says so
  RecognizerParams strict;
  strict.min_score = 1.0;
  const auto none = make_recognizer(world, strict);
  RecognitionExplanation why_none;
  CHECK(none.recognize(sc.segments, {}, nullptr, &why_none).empty());
  std::size_t scored = 0;
  for (const HypothesisRecord& h : why_none.hypotheses) {
    CHECK(h.stage != Stage::detected);
    if (h.stage == Stage::score) {
      ++scored;
      CHECK(h.reason.find("min_score 1") != std::string::npos);
    }
  }
  CHECK(scored >= 3);
  // without an explanation the detections are the same and name no record
  for (const Detection& d : rec.recognize(sc.segments)) CHECK(d.hypothesis == invalid_index);
}

TEST_CASE(
    "a group whose RANSAC or ICP pose is a refined hypothesis' pose is not refined or verified again, and "
    "the detections stay",
    "[pipeline][explain]") {
  const examples::SyntheticSceneWorld world;
  // at the default duplicates (1 cm, 15 deg) RANSAC's poses of one instance are already duplicates; within
  // 0.5 mm and 0.1 deg only ICP's are (it converges onto one pose from each of them)
  NmsParams tight;
  tight.max_translation = 0.0005;
  tight.max_rotation = 0.1 * 3.14159265 / 180.0;
  for (const NmsParams& nms : {NmsParams{}, tight}) {
    RecognizerParams skip, all_groups;
    skip.nms = all_groups.nms = nms;
    all_groups.skip_duplicate_groups = false;
    const auto rec = make_recognizer(world, skip);
    const auto every = make_recognizer(world, all_groups);
    REQUIRE(rec.params().skip_duplicate_groups);
    std::size_t skipped = 0, unverified = 0, duplicates_refined = 0;
    for (std::uint64_t seed = 1; seed <= 2; ++seed) {
      const examples::SyntheticScene sc = world.scene({0, 1, 2}, seed);
      RecognitionExplanation why, why_every;
      const std::vector<Detection> a = rec.recognize(sc.segments, {}, nullptr, &why);
      const std::vector<Detection> b = every.recognize(sc.segments, {}, nullptr, &why_every);
      INFO("scene seed " << seed << ", duplicates within " << nms.max_translation << " m");
      REQUIRE(a.size() == b.size());
      for (std::size_t i = 0; i < a.size(); ++i) {
        CHECK(a[i].object == b[i].object);
        CHECK(a[i].T_scene_model == b[i].T_scene_model);
        CHECK(a[i].T_refined == b[i].T_refined);
        CHECK(a[i].score == b[i].score);
      }
      for (const HypothesisRecord& h : why.hypotheses) {
        skipped += h.stage == Stage::duplicate && h.reason.find("not refined") != std::string::npos;
        unverified += h.stage == Stage::duplicate && h.reason.find("not verified") != std::string::npos;
      }
      for (const HypothesisRecord& h : why_every.hypotheses) {
        CHECK(h.reason.find("not refined") == std::string::npos);
        CHECK(h.reason.find("not verified") == std::string::npos);
        duplicates_refined += h.stage == Stage::duplicate;
      }
    }
    // the checks are reached on these scenes, and skip only groups that refining dropped as duplicates too
    CHECK(skipped + unverified > 0);
    CHECK(skipped + unverified <= duplicates_refined);
    if (nms.max_translation == tight.max_translation) CHECK(unverified > 0);
  }
}

TEST_CASE("recognize refuses a depth image of nearest depths over another window than free_space.window",
          "[pipeline][errors]") {
  const examples::SyntheticSceneWorld world;
  const auto rec = make_recognizer(world);
  const examples::SyntheticScene sc = world.scene({0}, 1);
  DepthImage other;
  other.width = other.height = 1;
  other.depth = {1.0f};
  other.nearest_window = rec.params().free_space.window + 1;
  CHECK_THROWS_WITH(rec.recognize(sc.segments, {}, &other), Catch::Contains("nearest depths over a window of 2"));
}

TEST_CASE("a support plane drops hypotheses that sink into it", "[pipeline][plane]") {
  const examples::SyntheticSceneWorld world;
  const auto rec = make_recognizer(world);
  const examples::SyntheticScene sc = world.scene({0, 1, 2}, 4);
  const std::vector<Detection> free = rec.recognize(sc.segments);
  REQUIRE(free.size() == 3);
  // a plane through the middle of object 0, facing the camera (n . p + d > 0 on the camera's side)
  const Eigen::Vector3f c = sc.T_scene_model[0].topRightCorner<3, 1>();
  const Eigen::Vector4f through(0, 0, -1, c.z());
  RecognitionExplanation why;
  const std::vector<Detection> cut = rec.recognize(sc.segments, {}, nullptr, &why, &through);
  CHECK(std::none_of(cut.begin(), cut.end(), [](const Detection& d) { return d.object == 0; }));
  CHECK(std::any_of(why.hypotheses.begin(), why.hypotheses.end(),
                    [](const HypothesisRecord& h) { return h.object == 0 && h.stage == Stage::support_plane; }));
  // far behind everything: nothing changes
  const Eigen::Vector4f behind(0, 0, -1, 100.0f);
  CHECK(rec.recognize(sc.segments, {}, nullptr, nullptr, &behind).size() == 3);
  RecognizerParams bad;
  bad.max_below_plane = 2.0;
  CHECK_THROWS_AS(make_recognizer(world, bad), c2f::invalid_argument);
}

TEST_CASE("stages: a replaced or wrapped stage runs in the built-in one's place, the others stay",
          "[pipeline][stages]") {
  const examples::SyntheticSceneWorld world;
  RecognizerParams p;
  p.num_threads = 1;  // the stages below count their calls and CHECK inside (Catch2 is not thread-safe)
  auto rec = make_recognizer(world, p);
  const examples::SyntheticScene sc = world.scene({0, 1, 2}, 3);
  const std::vector<Detection> base = rec.recognize(sc.segments);
  REQUIRE(base.size() == 3);
  const auto defaults = rec.stages();

  SECTION("the built-in stages wrapped: every one is called, the detections are the same bit for bit") {
    std::size_t coarse = 0, matching = 0, grouping = 0, pose = 0, refinement = 0, verifier = 0, checks = 0;
    std::vector<std::uint64_t> seeds;
    auto st = defaults;
    st.coarse = [&, f = defaults.coarse](const SceneSegment& s, const auto& dbs, const StageContext& c) {
      ++coarse;
      CHECK(dbs.size() == 1);
      CHECK(c.object == invalid_index);
      return f(s, dbs, c);
    };
    st.matching = [&, f = defaults.matching](const auto& db, DescriptorView q, const auto& surfaces,
                                             const MatchParams& mp, const StageContext& c) {
      ++matching;
      CHECK(c.type == 0);
      CHECK(mp.max_sq_dist == rec.params().matching.max_sq_dist);
      return f(db, q, surfaces, mp, c);
    };
    st.grouping = [&, f = defaults.grouping](const auto& m, const Eigen::Matrix3Xf& q, const Eigen::Matrix3Xf& mm,
                                             const StageContext& c) {
      ++grouping;
      return f(m, q, mm, c);
    };
    st.pose = [&, f = defaults.pose](const Eigen::Matrix3Xf& m, const Eigen::Matrix3Xf& s, const StageContext& c) {
      ++pose;
      seeds.push_back(c.seed);
      // the group's seed: from the base seed, the segment, the candidate and the group
      CHECK(c.seed ==
            detail::SplitMix64(p.ransac.seed, (std::uint64_t(c.segment) << 32) ^ (c.candidate << 16) ^ c.group).next());
      CHECK(c.object < 3);
      CHECK(c.threads == 1);
      CHECK(c.axis != nullptr);
      return f(m, s, c);
    };
    st.refinement = [&, f = defaults.refinement](const Eigen::Matrix3Xf& pts, const auto& model,
                                                 const Eigen::Matrix4f& T, const IcpAnchors* a, const StageContext& c) {
      ++refinement;
      return f(pts, model, T, a, c);
    };
    st.verifier = [&, f = defaults.verifier](const auto& model, const auto& seg, const Eigen::Matrix4f& T,
                                             const StageContext& c) {
      ++verifier;
      return f(model, seg, T, c);
    };
    std::size_t scene_steps = 0;
    for (auto* step : {&st.support, &st.nms, &st.consistency})
      *step = [&, f = *step](std::vector<Detection> hyps, const SceneInput& in) {
        ++scene_steps;
        CHECK(in.box_of(0).volume() > 0.0f);
        return f(std::move(hyps), in);
      };
    REQUIRE(st.validators.size() == 3);  // free space, support plane, colour
    for (auto& v : st.validators)
      v.check = [&, f = v.check](Detection& d, const auto& in, std::string& why) {
        ++checks;
        return f(d, in, why);
      };
    rec.set_stages(std::move(st));
    const std::vector<Detection> wrapped = rec.recognize(sc.segments);
    REQUIRE(wrapped.size() == base.size());
    for (std::size_t i = 0; i < base.size(); ++i) {
      CHECK(wrapped[i].object == base[i].object);
      CHECK(wrapped[i].T_scene_model == base[i].T_scene_model);
      CHECK(wrapped[i].score == base[i].score);
    }
    CHECK(coarse == sc.segments.size());
    CHECK(matching >= 3);
    CHECK(grouping >= 3);
    CHECK(pose >= 3);
    CHECK(refinement >= 3);
    CHECK(verifier >= 3);
    CHECK(checks >= 3 * 3);
    CHECK(scene_steps == 3);
    std::sort(seeds.begin(), seeds.end());
    CHECK(std::adjacent_find(seeds.begin(), seeds.end()) == seeds.end());  // one seed per group
  }

  SECTION("a pose stage of one's own (Umeyama on every pair of the group, no RANSAC) finds the same objects") {
    auto st = defaults;
    std::size_t calls = 0;
    st.pose = [&](const Eigen::Matrix3Xf& model, const Eigen::Matrix3Xf& scene, const StageContext&) {
      ++calls;
      const UmeyamaResult u = umeyama(model, scene);
      RansacResult r;
      r.converged = u.valid;
      r.T_target_source = u.T_target_source;
      r.num_inliers = u.valid ? std::size_t(model.cols()) : 0;
      for (std::size_t k = 0; k < r.num_inliers; ++k) r.inliers.push_back(k);
      return r;
    };
    rec.set_stages(st);
    const std::vector<Detection> dets = rec.recognize(sc.segments);
    CHECK(calls >= 3);
    REQUIRE(dets.size() == 3);
    for (const Detection& d : dets) {
      const PoseError e = pose_error(d.T_scene_model, sc.T_scene_model[d.object]);
      INFO(d.name << " error " << e.translation * 1000 << " mm " << e.rotation * 180 / M_PI << " deg");
      CHECK(e.translation < 0.005);
      CHECK(e.rotation * 180 / M_PI < 2.0);
      CHECK(d.stats.ransac_inliers == d.stats.group_size);  // its inliers: the whole group
    }
    // a pose stage that names a pair the group does not have is refused
    st.pose = [](const Eigen::Matrix3Xf& model, const Eigen::Matrix3Xf&, const StageContext&) {
      RansacResult r;
      r.converged = true;
      r.num_inliers = 3;
      r.inliers = {0, 1, std::size_t(model.cols())};
      return r;
    };
    rec.set_stages(st);
    CHECK_THROWS_AS(rec.recognize(sc.segments), invalid_argument);
  }

  SECTION("a validator of one's own drops a hypothesis, and the explanation says which and why") {
    auto st = defaults;
    st.validators.push_back({"not object_1", Stage::validator, [](Detection& d, const auto& in, std::string& why) {
                               CHECK(in.model.size() > 0);
                               if (d.object != 1) return true;
                               why = "object 1 is not wanted";
                               return false;
                             }});
    rec.set_stages(std::move(st));
    RecognitionExplanation explain;
    const std::vector<Detection> dets = rec.recognize(sc.segments, {}, nullptr, &explain);
    REQUIRE(dets.size() == 2);
    for (const Detection& d : dets) CHECK(d.object != 1);
    CHECK(std::any_of(explain.hypotheses.begin(), explain.hypotheses.end(), [](const HypothesisRecord& h) {
      return h.object == 1 && h.stage == Stage::validator && h.reason == "not object_1: object 1 is not wanted";
    }));
    CHECK(explanation_text(explain).find("validator: not object_1") != std::string::npos);
  }

  SECTION("a scene-level stage of one's own: only the best-scoring detection stands, the others end at nms") {
    auto st = defaults;
    st.nms = [](std::vector<Detection> hyps, const SceneInput&) {
      // (no std::stable_sort of Detections: its buffer is not aligned for their Eigen members)
      const auto best = std::max_element(hyps.begin(), hyps.end(),
                                         [](const Detection& a, const Detection& b) { return a.score < b.score; });
      return best == hyps.end() ? hyps : std::vector<Detection>{*best};
    };
    rec.set_stages(std::move(st));
    RecognitionExplanation explain;
    const std::vector<Detection> dets = rec.recognize(sc.segments, {}, nullptr, &explain);
    REQUIRE(dets.size() == 1);
    CHECK(dets[0].score == std::max({base[0].score, base[1].score, base[2].score}));
    std::size_t at_nms = 0;
    for (const HypothesisRecord& h : explain.hypotheses) at_nms += h.stage == Stage::nms;
    CHECK(at_nms >= 2);
  }

  SECTION("set_stages refuses an empty stage or check") {
    auto st = defaults;
    st.refinement = nullptr;
    CHECK_THROWS_AS(rec.set_stages(st), invalid_argument);
    st = defaults;
    st.validators.push_back({"empty", Stage::validator, nullptr});
    CHECK_THROWS_AS(rec.set_stages(st), invalid_argument);
    st = defaults;
    st.consistency = nullptr;
    CHECK_THROWS_AS(rec.set_stages(st), invalid_argument);
    st = defaults;
    st.validators.push_back(
        {"ends as detected", Stage::detected, [](Detection&, const auto&, std::string&) { return false; }});
    CHECK_THROWS_AS(rec.set_stages(st), invalid_argument);
    // what a stage of one's own gives back is checked: an object changed by a validator, a record that does not exist
    st = defaults;
    st.validators.push_back({"another object", Stage::validator, [](Detection& d, const auto&, std::string&) {
                               d.object = (d.object + 1) % 3;
                               return true;
                             }});
    rec.set_stages(st);
    CHECK_THROWS_AS(rec.recognize(sc.segments), invalid_argument);
    st = defaults;
    st.nms = [](std::vector<Detection> hyps, const SceneInput&) {
      for (Detection& d : hyps) d.hypothesis = 1000000;
      return hyps;
    };
    rec.set_stages(st);
    RecognitionExplanation explain;
    CHECK_THROWS_AS(rec.recognize(sc.segments, {}, nullptr, &explain), invalid_argument);
    rec.set_stages(defaults);
    // the built-in stages stand after a refused call
    const std::vector<Detection> again = rec.recognize(sc.segments);
    REQUIRE(again.size() == base.size());
    for (std::size_t i = 0; i < base.size(); ++i) CHECK(again[i].T_scene_model == base[i].T_scene_model);
  }
}
