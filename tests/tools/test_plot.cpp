// Tests of the chart rasteriser of the examples (examples/common/plot.hpp).
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "examples/common/plot.hpp"

using c2f::plot::Colour;
using c2f::plot::Image;

namespace {

const Colour kWhite{255, 255, 255};

/// Pixels of colour `c` in the rectangle [x0, x1] x [y0, y1] (inclusive).
int count_colour(const Image& img, Colour c, int x0 = 0, int y0 = 0, int x1 = -1, int y1 = -1) {
  if (x1 < 0) x1 = img.width - 1;
  if (y1 < 0) y1 = img.height - 1;
  int n = 0;
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) n += img.at(x, y) == c;
  return n;
}

int count_not(const Image& img, Colour c) { return img.width * img.height - count_colour(img, c); }

}  // namespace

TEST_CASE("plot: image basics and clipping", "[plot]") {
  Image img(4, 3, {1, 2, 3});
  REQUIRE(img.width == 4);
  REQUIRE(img.height == 3);
  REQUIRE(img.rgb.size() == 36u);
  CHECK(img.at(3, 2) == Colour{1, 2, 3});
  img.set(2, 1, {9, 8, 7});
  CHECK(img.at(2, 1) == Colour{9, 8, 7});
  CHECK(img.rgb[(1 * 4 + 2) * 3] == 9);  // row-major, top row first

  const std::vector<std::uint8_t> before = img.rgb;
  img.set(-1, 0, {0, 0, 0});
  img.set(4, 0, {0, 0, 0});
  img.set(0, -1, {0, 0, 0});
  img.set(0, 3, {0, 0, 0});
  img.set(std::numeric_limits<int>::min(), std::numeric_limits<int>::max(), {0, 0, 0});
  CHECK(img.rgb == before);
  CHECK(img.at(-5, 100) == Colour{0, 0, 0});

  c2f::plot::fill_rect(img, -100, -100, -1, 2, {0, 0, 0});  // entirely left of the image
  c2f::plot::fill_rect(img, 10, 0, 20, 2, {0, 0, 0});       // entirely right of it
  CHECK(img.rgb == before);
  c2f::plot::fill_rect(img, 5, 5, -5, -5, {4, 4, 4});  // reversed corners, covering everything
  CHECK(count_colour(img, {4, 4, 4}) == 12);
  c2f::plot::fill_rect(img, std::numeric_limits<int>::min(), 1, std::numeric_limits<int>::max(), 1, {5, 5, 5});
  CHECK(count_colour(img, {5, 5, 5}) == 4);

  Image empty(-3, 5);
  CHECK(empty.width == 0);
  CHECK(empty.rgb.empty());
  empty.set(0, 0, {0, 0, 0});
  c2f::plot::fill_rect(empty, 0, 0, 10, 10, {0, 0, 0});
  c2f::plot::draw_line(empty, 0, 0, 10, 10, {0, 0, 0});
  c2f::plot::draw_text(empty, 0, 0, "abc", {0, 0, 0}, 3);
}

TEST_CASE("plot: lines", "[plot]") {
  Image img(10, 10);
  c2f::plot::draw_line(img, 0, 0, 9, 9, {0, 0, 0});
  CHECK(count_not(img, kWhite) == 10);
  for (int i = 0; i < 10; ++i) CHECK(img.at(i, i) == Colour{0, 0, 0});

  Image h(10, 10);
  c2f::plot::draw_line(h, 7, 3, 2, 3, {0, 0, 0});  // right to left
  CHECK(count_colour(h, {0, 0, 0}, 2, 3, 7, 3) == 6);
  CHECK(count_not(h, kWhite) == 6);

  Image steep(10, 10);
  c2f::plot::draw_line(steep, 1, 0, 3, 9, {0, 0, 0});
  CHECK(count_not(steep, kWhite) == 10);  // one pixel per row

  Image clip(10, 10);
  c2f::plot::draw_line(clip, -1000, 5, 1000, 5, {0, 0, 0});
  c2f::plot::draw_line(clip, -50, -50, -10, 100, {0, 0, 0});  // entirely outside
  CHECK(count_not(clip, kWhite) == 10);
}

TEST_CASE("plot: text width and glyphs", "[plot]") {
  using c2f::plot::text_width;
  CHECK(text_width("") == 0);
  CHECK(text_width("A") == 5);
  CHECK(text_width("AB") == 11);
  CHECK(text_width("hello") == 29);
  CHECK(text_width("AB", 2) == 22);
  CHECK(text_width("abc", 3) == 51);
  CHECK(text_width("abc", 0) == text_width("abc", 1));

  Image img(20, 20);
  CHECK(c2f::plot::draw_text(img, 1, 1, "8", {0, 0, 0}) == 5);
  const int eight = count_not(img, kWhite);
  CHECK(eight > 10);
  CHECK(count_colour(img, {0, 0, 0}, 1, 1, 5, 7) == eight);  // inside its 5 x 7 box

  Image big(40, 40);
  CHECK(c2f::plot::draw_text(big, 0, 0, "8", {0, 0, 0}, 3) == 15);
  CHECK(count_not(big, kWhite) == 9 * eight);
  CHECK(count_colour(big, {0, 0, 0}, 0, 0, 14, 20) == 9 * eight);

  Image space(20, 20);
  CHECK(c2f::plot::draw_text(space, 1, 1, " ", {0, 0, 0}) == 5);
  CHECK(count_not(space, kWhite) == 0);

  Image two(30, 10);
  c2f::plot::draw_text(two, 0, 0, "88", {0, 0, 0});
  CHECK(count_not(two, kWhite) == 2 * eight);
  CHECK(count_colour(two, {0, 0, 0}, 5, 0, 5, 9) == 0);  // the 1-dot gap

  // Every printable glyph stays in its 5 x 7 box, and differs from every other one.
  std::vector<std::vector<std::uint8_t>> glyphs;
  for (int ch = 32; ch <= 126; ++ch) {
    Image g(7, 9);
    c2f::plot::draw_text(g, 1, 1, std::string(1, char(ch)), {0, 0, 0});
    INFO("character " << ch << " '" << char(ch) << "'");
    CHECK(count_colour(g, {0, 0, 0}, 1, 1, 5, 7) == count_not(g, kWhite));
    if (ch != ' ') CHECK(count_not(g, kWhite) > 0);
    glyphs.push_back(g.rgb);
  }
  for (std::size_t a = 0; a < glyphs.size(); ++a)
    for (std::size_t b = a + 1; b < glyphs.size(); ++b) {
      INFO("characters '" << char(32 + a) << "' and '" << char(32 + b) << "'");
      CHECK(glyphs[a] != glyphs[b]);
    }

  // Characters outside printable ASCII are drawn as '?'.
  Image q(7, 9), tab(7, 9);
  c2f::plot::draw_text(q, 1, 1, "?", {0, 0, 0});
  c2f::plot::draw_text(tab, 1, 1, "\t", {0, 0, 0});
  CHECK(q.rgb == tab.rgb);

  // Text partly or wholly outside the image does not crash.
  Image small(8, 8);
  c2f::plot::draw_text(small, -20, -3, "clipped text", {0, 0, 0}, 2);
  c2f::plot::draw_text(small, 1000, 1000, "far away", {0, 0, 0}, 5);
}

TEST_CASE("plot: nice numbers", "[plot]") {
  using c2f::plot::detail::nice_ceil;
  CHECK(nice_ceil(0.7) == Approx(1));
  CHECK(nice_ceil(1) == Approx(1));
  CHECK(nice_ceil(1.2) == Approx(2));
  CHECK(nice_ceil(3) == Approx(5));
  CHECK(nice_ceil(7.5) == Approx(10));
  CHECK(nice_ceil(42) == Approx(50));
  CHECK(nice_ceil(0.03) == Approx(0.05));
  CHECK(nice_ceil(0) == 1);
  CHECK(nice_ceil(std::nan("")) == 1);
}

TEST_CASE("plot: histogram panel puts the bars where the data is", "[plot]") {
  const Colour bar{200, 30, 30};
  const int w = 300, h = 200;
  SECTION("all values in the first bin") {
    Image img(w, h);
    c2f::plot::histogram_panel(img, 0, 0, w, h, {0.1, 0.2, 0.3, 0.05, 0.45}, 10.0, 20, "first bin", bar);
    CHECK(count_colour(img, bar, 0, 0, w / 4, h - 1) > 20);
    CHECK(count_colour(img, bar, w / 4, 0, w - 1, h - 1) == 0);
  }
  SECTION("all values above the maximum fall into the last bin") {
    Image img(w, h);
    c2f::plot::histogram_panel(img, 0, 0, w, h, {50, 60, 1e9}, 10.0, 20, "last bin", bar);
    CHECK(count_colour(img, bar, 0, 0, w / 2, h - 1) == 0);
    CHECK(count_colour(img, bar, 3 * w / 4, 0, w - 1, h - 1) > 20);
  }
  SECTION("the tallest bar is the fullest bin") {
    Image img(w, h);
    std::vector<double> values(10, 1.0);  // bin 0 of 4 on [0, 8): 10 values
    values.insert(values.end(), 2, 7.0);  // bin 3: 2 values
    c2f::plot::histogram_panel(img, 0, 0, w, h, values, 8.0, 4, "tallest", bar);
    auto height = [&](int x0, int x1) {
      int best = 0;
      for (int x = x0; x <= x1; ++x) best = std::max(best, count_colour(img, bar, x, 0, x, h - 1));
      return best;
    };
    const int first = height(0, w / 4), last = height(3 * w / 4, w - 1);
    CHECK(first > 0);
    CHECK(last > 0);
    CHECK(first > 4 * last);
    CHECK(count_colour(img, bar, w / 4 + 25, 0, 3 * w / 4 - 25, h - 1) == 0);  // bins 1 and 2 are empty
  }
  SECTION("the panel is placed at its offset") {
    Image img(2 * w, h);
    c2f::plot::histogram_panel(img, w, 0, w, h, {1, 2, 3}, 5.0, 5, "offset", bar);
    CHECK(count_colour(img, kWhite, 0, 0, w - 1, h - 1) == w * h);  // the left half stays white
    CHECK(count_colour(img, bar, w, 0, 2 * w - 1, h - 1) > 0);
  }
  SECTION("no data, NaN and infinity") {
    Image none(w, h), bad(w, h);
    c2f::plot::histogram_panel(none, 0, 0, w, h, {}, 10.0, 20, "empty", bar);
    const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
    c2f::plot::histogram_panel(bad, 0, 0, w, h, {nan, inf, -inf}, 10.0, 20, "empty", bar);
    CHECK(count_colour(none, bar) == 0);
    CHECK(count_not(none, kWhite) > 0);  // title, axes, "no data"
    CHECK(none.rgb == bad.rgb);
    Image mixed(w, h), clean(w, h);
    c2f::plot::histogram_panel(mixed, 0, 0, w, h, {nan, 1.0, inf, 2.0}, 10.0, 20, "mixed", bar);
    c2f::plot::histogram_panel(clean, 0, 0, w, h, {1.0, 2.0}, 10.0, 20, "mixed", bar);
    CHECK(mixed.rgb == clean.rgb);
  }
  SECTION("degenerate arguments do not crash") {
    Image img(w, h);
    c2f::plot::histogram_panel(img, 0, 0, w, h, {1, 2}, 0.0, 0, "zero max, zero bins", bar);
    c2f::plot::histogram_panel(img, 0, 0, w, h, {1, 2}, -5.0, -3, "negative", bar);
    c2f::plot::histogram_panel(img, 0, 0, w, h, {1, 2}, std::nan(""), 1 << 30, "nan max, many bins", bar);
    c2f::plot::histogram_panel(img, -100, -100, 50, 50, {1, 2}, 3.0, 5, "outside", bar);
    c2f::plot::histogram_panel(img, 10, 10, 3, 3, {1, 2}, 3.0, 5, "tiny", bar);
    c2f::plot::histogram_panel(img, 0, 0, w, h, {-1, -2}, 3.0, 5, "negative values", bar);
    CHECK(count_colour(img, bar) > 0);
  }
}

TEST_CASE("plot: per-axis error figure", "[plot]") {
  const std::array<std::vector<double>, 3> t{{{0.5, 1.0, 2.5, 3.0}, {0.2, 0.4}, {4.0, 7.5}}};
  const std::array<std::vector<double>, 3> r{{{0.1, 0.2}, {}, {0.3, std::nan("")}}};
  const Image img = c2f::plot::per_axis_error_figure(t, r, "Pose errors per axis");
  CHECK(img.width == 960);
  CHECK(img.height == 640);
  CHECK(img.rgb.size() == 960u * 640u * 3u);
  CHECK(count_not(img, kWhite) > 1000);
  // Something is drawn in each of the six panels.
  for (int row = 0; row < 2; ++row)
    for (int col = 0; col < 3; ++col)
      CHECK(count_colour(img, kWhite, col * 320, 44 + row * 298, col * 320 + 319, 44 + row * 298 + 297) < 320 * 298);
  // Deterministic.
  CHECK(c2f::plot::per_axis_error_figure(t, r, "Pose errors per axis").rgb == img.rgb);
  const Image empty = c2f::plot::per_axis_error_figure({}, {}, "");
  CHECK(empty.width == 960);
  CHECK(count_not(empty, kWhite) > 0);
}

TEST_CASE("plot: line chart", "[plot]") {
  std::vector<c2f::plot::Series> series(2);
  series[0] = {"recall", {0, 1, 2, 3}, {0.2, 0.5, 0.7, 0.9}};
  series[1] = {"precision", {0, 1, 2, 3}, {0.9, 0.8, std::nan(""), 0.6}};
  const Image img = c2f::plot::line_chart(series, "Recall and precision", "noise [mm]", "rate");
  CHECK(img.width == 800);
  CHECK(img.height == 500);
  const Colour c0 = c2f::plot::series_colour(0), c1 = c2f::plot::series_colour(1);
  CHECK(c0 != c1);
  CHECK(count_colour(img, c0) > 50);
  CHECK(count_colour(img, c1) > 50);
  CHECK(count_colour(img, c2f::plot::series_colour(2)) == 0);

  // The first series rises: its pixels on the left lie lower (greater y) than on the right.
  auto mean_y = [&](Colour c, int x0, int x1) {
    double sum = 0;
    int n = 0;
    for (int y = 40; y < 440; ++y)
      for (int x = x0; x <= x1; ++x)
        if (img.at(x, y) == c) sum += y, ++n;
    return n ? sum / n : -1.0;
  };
  CHECK(mean_y(c0, 80, 200) > mean_y(c0, 400, 550));

  SECTION("log x, negative values and skipped points") {
    std::vector<c2f::plot::Series> s(3);
    s[0] = {"a", {0.01, 0.1, 1, 10, 100}, {1, 2, 3, 4, 5}};
    s[1] = {"b", {-1, 0, 1, 1000}, {-3, 2, 1, 0}};  // x <= 0 skipped on a log axis
    s[2] = {"c", {1, 2}, {std::numeric_limits<double>::infinity(), 1}};
    const Image lg = c2f::plot::line_chart(s, "log", "x", "y", true);
    CHECK(count_colour(lg, c2f::plot::series_colour(0)) > 50);
    CHECK(count_colour(lg, c2f::plot::series_colour(1)) > 20);
    const Image lin = c2f::plot::line_chart(s, "linear", "x", "y");
    CHECK(count_colour(lin, c2f::plot::series_colour(1)) > 20);
  }
  SECTION("no data") {
    const Image none = c2f::plot::line_chart({}, "", "", "");
    CHECK(none.width == 800);
    CHECK(count_not(none, kWhite) > 0);
    std::vector<c2f::plot::Series> s(1);
    s[0] = {"mismatched", {1, 2, 3}, {}};
    const Image mismatched = c2f::plot::line_chart(s, "t", "x", "y", true);
    CHECK(count_colour(mismatched, c2f::plot::series_colour(0)) > 0);  // the legend only
  }
}
