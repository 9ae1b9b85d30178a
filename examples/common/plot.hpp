#pragma once
/// @file
/// A small chart rasteriser for the examples and benchmarks, with no dependency beyond the standard library: an
/// RGB8 image, lines, rectangles, text in an embedded 5x7 bitmap font (printable ASCII), histogram panels, the
/// figure of per-axis pose errors (translation and rotation about X, Y, Z) and line charts with a legend. Everything
/// is deterministic and throws nothing for ordinary input; NaN and infinite values are skipped. Writing the buffer to
/// a file (PNG, PPM) is left to the caller.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace c2f::plot {

using Colour = std::array<std::uint8_t, 3>;

/// An RGB8 raster: row-major, 3 bytes per pixel, top row first.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;

  /// A `w` x `h` image filled with `background` (negative sizes give an empty image).
  Image(int w, int h, Colour background = {255, 255, 255}) : width(std::max(w, 0)), height(std::max(h, 0)) {
    rgb.resize(std::size_t(width) * std::size_t(height) * 3);
    for (std::size_t i = 0; i < rgb.size(); i += 3)
      std::copy(background.begin(), background.end(), rgb.begin() + std::ptrdiff_t(i));
  }
  /// Sets one pixel; pixels outside the image are ignored.
  void set(int x, int y, Colour c) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;
    std::copy(c.begin(), c.end(), rgb.begin() + (std::ptrdiff_t(y) * width + x) * 3);
  }
  /// The pixel at (x, y); black outside the image.
  Colour at(int x, int y) const {
    if (x < 0 || y < 0 || x >= width || y >= height) return {0, 0, 0};
    const auto i = std::size_t((std::ptrdiff_t(y) * width + x) * 3);
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
  }
};

/// A 1-pixel line from (x0, y0) to (x1, y1), both ends included (Bresenham); the parts outside the image are skipped.
inline void draw_line(Image& img, int x0, int y0, int x1, int y1, Colour c) {
  if ((x0 < 0 && x1 < 0) || (y0 < 0 && y1 < 0) || (x0 >= img.width && x1 >= img.width) ||
      (y0 >= img.height && y1 >= img.height))
    return;
  const long long dx = std::llabs(static_cast<long long>(x1) - x0), dy = -std::llabs(static_cast<long long>(y1) - y0);
  const int sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1;
  long long err = dx + dy, x = x0, y = y0;
  bool entered = false;
  for (;;) {
    if (x >= 0 && y >= 0 && x < img.width && y < img.height) {
      img.set(int(x), int(y), c);
      entered = true;
    } else if (entered) {
      return;  // a segment leaves the image at most once
    }
    if (x == x1 && y == y1) return;
    const long long e2 = 2 * err;
    if (e2 >= dy) err += dy, x += sx;
    if (e2 <= dx) err += dx, y += sy;
  }
}

/// Fills the rectangle with corners (x0, y0) and (x1, y1), both included, in either order; clipped to the image.
inline void fill_rect(Image& img, int x0, int y0, int x1, int y1, Colour c) {
  if (x0 > x1) std::swap(x0, x1);
  if (y0 > y1) std::swap(y0, y1);
  x0 = std::max(x0, 0), y0 = std::max(y0, 0), x1 = std::min(x1, img.width - 1), y1 = std::min(y1, img.height - 1);
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) img.set(x, y, c);
}

namespace detail {

/// 5x7 glyphs of ASCII 32..126: 7 rows, top first, bit 4 the leftmost column.
inline constexpr std::uint8_t kFont[95][7] = {
    {0, 0, 0, 0, 0, 0, 0},        {4, 4, 4, 4, 4, 0, 4},        {10, 10, 10, 0, 0, 0, 0},      // space ! "
    {10, 10, 31, 10, 31, 10, 10}, {4, 15, 20, 14, 5, 30, 4},    {24, 25, 2, 4, 8, 19, 3},      // # $ %
    {12, 18, 20, 8, 21, 18, 13},  {4, 4, 8, 0, 0, 0, 0},        {2, 4, 8, 8, 8, 4, 2},         // & ' (
    {8, 4, 2, 2, 2, 4, 8},        {0, 4, 21, 14, 21, 4, 0},     {0, 4, 4, 31, 4, 4, 0},        // ) * +
    {0, 0, 0, 0, 12, 4, 8},       {0, 0, 0, 31, 0, 0, 0},       {0, 0, 0, 0, 0, 12, 12},       // , - .
    {0, 1, 2, 4, 8, 16, 0},       {14, 17, 19, 21, 25, 17, 14}, {4, 12, 4, 4, 4, 4, 14},       // / 0 1
    {14, 17, 1, 2, 4, 8, 31},     {31, 2, 4, 2, 1, 17, 14},     {2, 6, 10, 18, 31, 2, 2},      // 2 3 4
    {31, 16, 30, 1, 1, 17, 14},   {6, 8, 16, 30, 17, 17, 14},   {31, 1, 2, 4, 8, 8, 8},        // 5 6 7
    {14, 17, 17, 14, 17, 17, 14}, {14, 17, 17, 15, 1, 2, 12},   {0, 12, 12, 0, 12, 12, 0},     // 8 9 :
    {0, 12, 12, 0, 12, 4, 8},     {2, 4, 8, 16, 8, 4, 2},       {0, 0, 31, 0, 31, 0, 0},       // ; < =
    {8, 4, 2, 1, 2, 4, 8},        {14, 17, 1, 2, 4, 0, 4},      {14, 17, 1, 13, 21, 21, 14},   // > ? @
    {14, 17, 17, 31, 17, 17, 17}, {30, 17, 17, 30, 17, 17, 30}, {14, 17, 16, 16, 16, 17, 14},  // A B C
    {28, 18, 17, 17, 17, 18, 28}, {31, 16, 16, 30, 16, 16, 31}, {31, 16, 16, 30, 16, 16, 16},  // D E F
    {14, 17, 16, 23, 17, 17, 15}, {17, 17, 17, 31, 17, 17, 17}, {14, 4, 4, 4, 4, 4, 14},       // G H I
    {7, 2, 2, 2, 2, 18, 12},      {17, 18, 20, 24, 20, 18, 17}, {16, 16, 16, 16, 16, 16, 31},  // J K L
    {17, 27, 21, 21, 17, 17, 17}, {17, 17, 25, 21, 19, 17, 17}, {14, 17, 17, 17, 17, 17, 14},  // M N O
    {30, 17, 17, 30, 16, 16, 16}, {14, 17, 17, 17, 21, 18, 13}, {30, 17, 17, 30, 20, 18, 17},  // P Q R
    {15, 16, 16, 14, 1, 1, 30},   {31, 4, 4, 4, 4, 4, 4},       {17, 17, 17, 17, 17, 17, 14},  // S T U
    {17, 17, 17, 17, 17, 10, 4},  {17, 17, 17, 21, 21, 21, 10}, {17, 17, 10, 4, 10, 17, 17},   // V W X
    {17, 17, 17, 10, 4, 4, 4},    {31, 1, 2, 4, 8, 16, 31},     {14, 8, 8, 8, 8, 8, 14},       // Y Z [
    {0, 16, 8, 4, 2, 1, 0},       {14, 2, 2, 2, 2, 2, 14},      {4, 10, 17, 0, 0, 0, 0},       // \ ] ^
    {0, 0, 0, 0, 0, 0, 31},       {8, 4, 2, 0, 0, 0, 0},        {0, 0, 14, 1, 15, 17, 15},     // _ ` a
    {16, 16, 22, 25, 17, 17, 30}, {0, 0, 14, 16, 16, 17, 14},   {1, 1, 13, 19, 17, 17, 15},    // b c d
    {0, 0, 14, 17, 31, 16, 14},   {6, 9, 8, 28, 8, 8, 8},       {0, 0, 15, 17, 15, 1, 14},     // e f g
    {16, 16, 22, 25, 17, 17, 17}, {4, 0, 12, 4, 4, 4, 14},      {2, 0, 6, 2, 2, 18, 12},       // h i j
    {16, 16, 18, 20, 24, 20, 18}, {12, 4, 4, 4, 4, 4, 14},      {0, 0, 26, 21, 21, 17, 17},    // k l m
    {0, 0, 22, 25, 17, 17, 17},   {0, 0, 14, 17, 17, 17, 14},   {0, 0, 30, 17, 30, 16, 16},    // n o p
    {0, 0, 13, 19, 15, 1, 1},     {0, 0, 22, 25, 16, 16, 16},   {0, 0, 14, 16, 14, 1, 30},     // q r s
    {8, 8, 28, 8, 8, 9, 6},       {0, 0, 17, 17, 17, 19, 13},   {0, 0, 17, 17, 17, 10, 4},     // t u v
    {0, 0, 17, 17, 21, 21, 10},   {0, 0, 17, 10, 4, 10, 17},    {0, 0, 17, 17, 15, 1, 14},     // w x y
    {0, 0, 31, 2, 4, 8, 31},      {2, 4, 4, 8, 4, 4, 2},        {4, 4, 4, 4, 4, 4, 4},         // z { |
    {8, 4, 4, 2, 4, 4, 8},        {0, 0, 8, 21, 2, 0, 0},                                      // } ~
};

/// The glyph of `ch`; characters outside 32..126 are drawn as '?'.
inline const std::uint8_t* glyph(char ch) {
  const auto u = static_cast<unsigned char>(ch);
  return kFont[(u < 32 || u > 126 ? '?' : u) - 32];
}

/// Draws `s` reading upwards (rotated 90 degrees counter-clockwise), the tops of the glyphs to the left: the text's
/// left edge is column `x`, its first glyph ends at row `y`.
inline void draw_text_up(Image& img, int x, int y, const std::string& s, Colour c, int scale = 1) {
  scale = std::max(scale, 1);
  int u0 = 0;
  for (char ch : s) {
    const std::uint8_t* g = glyph(ch);
    for (int r = 0; r < 7; ++r)
      for (int col = 0; col < 5; ++col)
        if ((g[r] >> (4 - col)) & 1) {
          const int px = x + r * scale, py = y - u0 - col * scale;
          fill_rect(img, px, py - scale + 1, px + scale - 1, py, c);
        }
    u0 += 6 * scale;
  }
}

/// `v` rounded up to 1, 2 or 5 x 10^k; `mantissa` receives the 1, 2 or 5. Not positive or not finite: 1.
inline double nice_ceil(double v, int* mantissa = nullptr) {
  int m = 1;
  double out = 1;
  if (v > 0 && std::isfinite(v)) {
    const double base = std::pow(10.0, std::floor(std::log10(v)));
    out = v;
    for (int f : {1, 2, 5, 10})
      if (f * base >= v * (1 - 1e-9)) {
        m = f == 10 ? 1 : f, out = f * base;
        break;
      }
  }
  if (mantissa) *mantissa = m;
  return out;
}

/// A tick label: up to 4 decimals without trailing zeros, or 3 significant digits for very small or large values.
inline std::string format_number(double v) {
  char buf[64];
  const double a = std::fabs(v);
  if (a == 0) return "0";
  if (a >= 1e-3 && a < 1e6) {
    std::snprintf(buf, sizeof buf, "%.4f", v);
    std::string s = buf;
    while (s.back() == '0') s.pop_back();
    if (s.back() == '.') s.pop_back();
    return s;
  }
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

/// A mean or median: 2 decimals (none from 1000 on, 3 significant digits from 10^6 on).
inline std::string format_stat(double v) {
  char buf[64];
  const double a = std::fabs(v);
  std::snprintf(buf, sizeof buf, a < 1000 ? "%.2f" : a < 1e6 ? "%.0f" : "%.3g", v);
  return buf;
}

/// An axis: [lo, hi] with ticks every `step` from lo (in decades of x when `log`).
struct Axis {
  double lo = 0, hi = 1, step = 0.2;
  bool log = false;
  /// The tick values (lo, lo + step, ..., hi), values within rounding of 0 snapped to 0.
  std::vector<double> ticks() const {
    std::vector<double> t;
    const int n = int(std::lround((hi - lo) / step));
    for (int i = 0; i <= n && i <= 100; ++i) {
      const double v = lo + i * step;
      t.push_back(std::fabs(v) < step * 1e-6 ? 0.0 : v);
    }
    return t;
  }
  std::string label(double t) const { return format_number(log ? std::pow(10.0, t) : t); }
};

/// From 0 (or below it for negative data) to nice limits of [mn, mx]; 0..1 without data (mn > mx) or all zeros.
inline Axis linear_axis(double mn, double mx) {
  Axis a;
  if (mn > mx) return a;
  const double top = std::max(mx, 0.0), bottom = std::max(-mn, 0.0), big = std::max(top, bottom);
  if (!(big > 0)) return a;
  int m = 1;
  const double n = nice_ceil(big, &m);
  a.step = n / (m == 2 ? 4 : 5);
  a.hi = top == big ? n : std::ceil(top / a.step - 1e-9) * a.step;
  a.lo = bottom == big ? -n : -std::ceil(bottom / a.step - 1e-9) * a.step;
  return a;
}

/// Whole decades around [mn, mx] (log10 of x), at most about 10 labelled ticks; 10^0..10^1 without data.
inline Axis log_axis(double mn, double mx) {
  Axis a;
  a.log = true, a.step = 1;
  if (mn > mx) return a;
  a.lo = std::floor(mn + 1e-9), a.hi = std::ceil(mx - 1e-9);
  if (a.hi <= a.lo) a.hi = a.lo + 1;
  a.step = std::max(1.0, std::ceil((a.hi - a.lo) / 10));
  a.hi = a.lo + std::ceil((a.hi - a.lo) / a.step) * a.step;
  return a;
}

/// Maps `v` of [lo, hi] onto pixels [p0, p1].
inline int to_pixel(double v, double lo, double hi, int p0, int p1) {
  const double p = p0 + (v - lo) / (hi - lo) * (p1 - p0);
  return int(std::lround(std::clamp(p, -1e6, 1e6)));
}

/// A point marker of shape `kind` % 4 (square, diamond, triangle, cross) centred at (x, y).
inline void draw_marker(Image& img, int x, int y, int kind, Colour c) {
  switch (kind % 4) {
    case 0:
      fill_rect(img, x - 2, y - 2, x + 2, y + 2, c);
      break;
    case 1:
      for (int d = -3; d <= 3; ++d) draw_line(img, x - (3 - std::abs(d)), y + d, x + (3 - std::abs(d)), y + d, c);
      break;
    case 2:
      for (int r = 0; r < 7; ++r) draw_line(img, x - r / 2, y - 3 + r, x + r / 2, y - 3 + r, c);
      break;
    default:
      for (int o = 0; o <= 1; ++o) {
        draw_line(img, x - 3 + o, y - 3, x + 3 + o, y + 3, c);
        draw_line(img, x - 3 + o, y + 3, x + 3 + o, y - 3, c);
      }
  }
}

inline constexpr Colour kInk{0, 0, 0}, kGrey{90, 90, 90}, kGrid{228, 228, 228};

}  // namespace detail

/// The width of `s` drawn by draw_text: 6 * scale per character (5 dots and a 1-dot gap), less the last gap.
inline int text_width(const std::string& s, int scale = 1) {
  scale = std::max(scale, 1);
  return s.empty() ? 0 : int(s.size()) * 6 * scale - scale;
}

/// Draws `s` with its top-left corner at (x, y) in the 5x7 font, each font dot `scale` x `scale` pixels (scale < 1:
/// 1), 1 dot between glyphs; characters outside 32..126 are drawn as '?'. Returns the width drawn (text_width).
inline int draw_text(Image& img, int x, int y, const std::string& s, Colour c, int scale = 1) {
  scale = std::max(scale, 1);
  int x0 = x;
  for (char ch : s) {
    const std::uint8_t* g = detail::glyph(ch);
    for (int r = 0; r < 7; ++r)
      for (int col = 0; col < 5; ++col)
        if ((g[r] >> (4 - col)) & 1) {
          const int px = x0 + col * scale, py = y + r * scale;
          fill_rect(img, px, py, px + scale - 1, py + scale - 1, c);
        }
    x0 += 6 * scale;
  }
  return text_width(s, scale);
}

/// The colour of series `i` in line_chart (10 distinct colours, repeating).
inline Colour series_colour(std::size_t i) {
  static constexpr Colour palette[10] = {{31, 119, 180},  {255, 127, 14}, {44, 160, 44},   {214, 39, 40},
                                         {148, 103, 189}, {140, 86, 75},  {227, 119, 194}, {127, 127, 127},
                                         {188, 189, 34},  {23, 190, 207}};
  return palette[i % 10];
}

/// A histogram panel in the rectangle at (x, y) of `w` x `h` pixels: `bins` bars from 0 to `max_value` (values above
/// it fall into the last bar, negative ones into the first; max_value not positive: 1; bins clamped to 1..4096), an x
/// axis labelled 0, max/2 and max, a y axis labelled with the count of the tallest bar, `title` above and the mean
/// and median of the values under it. NaN and infinite values are skipped; with none left the panel says "no data".
inline void histogram_panel(Image& img, int x, int y, int w, int h, const std::vector<double>& values, double max_value,
                            int bins, const std::string& title, Colour bar_colour) {
  using namespace detail;
  if (!(max_value > 0) || !std::isfinite(max_value)) max_value = 1;
  bins = std::clamp(bins, 1, 4096);
  std::vector<double> v;
  for (double d : values)
    if (std::isfinite(d)) v.push_back(d);
  std::vector<long long> counts(std::size_t(bins), 0);
  for (double d : v) {
    const double f = d / max_value * bins;
    ++counts[std::size_t(f <= 0 ? 0 : f >= bins ? bins - 1 : int(f))];
  }
  const long long peak = *std::max_element(counts.begin(), counts.end());

  const int pad = 4, ts = text_width(title, 2) <= w - 2 * pad ? 2 : 1;
  draw_text(img, x + (w - text_width(title, ts)) / 2, y + pad, title, kInk, ts);
  const int stats_y = y + pad + 7 * ts + 5;
  if (!v.empty()) {
    double mean = 0;
    for (double d : v) mean += d / double(v.size());
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    const double median = n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
    const std::string stats = "mean " + format_stat(mean) + "  median " + format_stat(median);
    draw_text(img, x + (w - text_width(stats)) / 2, stats_y, stats, kGrey);
  }

  const std::string peak_label = std::to_string(peak), max_label = format_number(max_value);
  const int left = x + pad + std::max(text_width(peak_label), text_width("0")) + 4;
  const int right = x + w - 1 - pad - text_width(max_label) / 2, top = stats_y + 7 + 9, bottom = y + h - 1 - pad - 12;
  if (right - left < 4 || bottom - top < 4) return;  // too small for a chart

  const int pw = right - left;
  for (int i = 0; i < bins && peak > 0; ++i) {
    if (counts[std::size_t(i)] == 0) continue;
    int x0 = left + 1 + int(static_cast<long long>(pw) * i / bins),
        x1 = left + int(static_cast<long long>(pw) * (i + 1) / bins);
    if (x1 - x0 >= 3) --x1;  // a 1-pixel gap between wide bars
    const int bar = std::max(1, int(std::lround(double(counts[std::size_t(i)]) / double(peak) * (bottom - top))));
    fill_rect(img, x0, bottom - bar, std::max(x0, x1), bottom - 1, bar_colour);
  }
  draw_line(img, left, top, left, bottom, kInk);
  draw_line(img, left, bottom, right, bottom, kInk);
  for (int k = 0; k <= 2; ++k) {
    const int px = left + pw * k / 2;
    const std::string label = format_number(max_value * k / 2);
    draw_line(img, px, bottom, px, bottom + 3, kInk);
    draw_text(img, px - text_width(label) / 2, bottom + 5, label, kInk);
  }
  if (v.empty()) {
    draw_text(img, left + (pw - text_width("no data", 2)) / 2, (top + bottom) / 2 - 7, "no data", kGrey, 2);
    return;
  }
  draw_line(img, left - 3, top, left, top, kInk);
  draw_text(img, left - 5 - text_width(peak_label), top - 3, peak_label, kInk);
  draw_text(img, left - 5 - text_width("0"), bottom - 3, "0", kInk);
}

/// The figure of per-axis pose errors, 960 x 640 pixels: `title` above 2 x 3 histogram panels, the top row the
/// translation errors [mm] about X, Y and Z, the bottom row the rotation errors [deg]. Each row's histograms run from 0
/// to the row's largest value rounded up to 1, 2 or 5 x 10^k, at least 1.
inline Image per_axis_error_figure(const std::array<std::vector<double>, 3>& translation_mm,
                                   const std::array<std::vector<double>, 3>& rotation_deg, const std::string& title) {
  Image img(960, 640);
  const int ts = text_width(title, 3) <= 940 ? 3 : text_width(title, 2) <= 940 ? 2 : 1;
  draw_text(img, (960 - text_width(title, ts)) / 2, 10, title, detail::kInk, ts);
  const int header = 44, ph = (640 - header) / 2;
  const char* axes[3] = {"X", "Y", "Z"};
  for (int row = 0; row < 2; ++row) {
    const auto& data = row == 0 ? translation_mm : rotation_deg;
    double mx = 0;
    for (const auto& values : data)
      for (double d : values)
        if (std::isfinite(d)) mx = std::max(mx, d);
    const double max_value = std::max(1.0, detail::nice_ceil(mx));
    for (int col = 0; col < 3; ++col) {
      const std::string name =
          std::string(row == 0 ? "translation " : "rotation ") + axes[col] + (row == 0 ? " [mm]" : " [deg]");
      const Colour colour = row == 0 ? Colour{31, 119, 180} : Colour{255, 127, 14};
      histogram_panel(img, col * 320, header + row * ph, 320, ph, data[std::size_t(col)], max_value, 20, name, colour);
    }
  }
  return img;
}

/// One named series of a line chart: points (x[i], y[i]) for i below the shorter of the two.
struct Series {
  std::string name;
  std::vector<double> x, y;
};

/// A line chart of `series`, 800 x 500 pixels: axes from 0 to nice maxima (below 0 only for negative data; x in
/// decades when `log_x`, x <= 0 then skipped), grid and tick labels, axis titles, a legend on the right with each
/// series' name in its colour (series_colour) and marker, lines between consecutive valid points (a NaN or infinite
/// value breaks the line) and a marker at each point. Without any valid point the chart says "no data".
inline Image line_chart(const std::vector<Series>& series, const std::string& title, const std::string& x_label,
                        const std::string& y_label, bool log_x = false) {
  using namespace detail;
  const int W = 800, H = 500;
  Image img(W, H);
  auto valid = [&](const Series& s, std::size_t i) {
    return std::isfinite(s.x[i]) && std::isfinite(s.y[i]) && (!log_x || s.x[i] > 0);
  };
  double x_min = 1, x_max = 0, y_min = 1, y_max = 0;  // empty while min > max
  for (const Series& s : series)
    for (std::size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!valid(s, i)) continue;
      const double xv = log_x ? std::log10(s.x[i]) : s.x[i];
      const bool first = x_min > x_max;
      x_min = first ? xv : std::min(x_min, xv), x_max = first ? xv : std::max(x_max, xv);
      y_min = first ? s.y[i] : std::min(y_min, s.y[i]), y_max = first ? s.y[i] : std::max(y_max, s.y[i]);
    }
  const bool empty = x_min > x_max;
  const Axis ax = log_x ? log_axis(x_min, x_max) : linear_axis(x_min, x_max), ay = linear_axis(y_min, y_max);

  const int ts = text_width(title, 2) <= W - 20 ? 2 : 1;
  draw_text(img, (W - text_width(title, ts)) / 2, 10, title, kInk, ts);
  int y_label_w = 0, legend_w = 0;
  for (double t : ay.ticks()) y_label_w = std::max(y_label_w, text_width(ay.label(t)));
  for (const Series& s : series) legend_w = std::min(240, std::max(legend_w, text_width(s.name) + 44));
  const int left = 10 + 7 + 10 + y_label_w + 6, right = W - 20 - (legend_w ? legend_w + 12 : 0), top = 40,
            bottom = H - 10 - 7 - 8 - 7 - 6;
  auto px = [&](double v) { return to_pixel(v, ax.lo, ax.hi, left, right); };
  auto py = [&](double v) { return to_pixel(v, ay.lo, ay.hi, bottom, top); };

  // Grid, ticks and labels.
  const std::vector<double> xt = ax.ticks(), yt = ay.ticks();
  if (ax.log && ax.step == 1)
    for (double d = ax.lo; d < ax.hi; ++d)
      for (int k = 2; k <= 9; ++k) {
        const int p = px(d + std::log10(k));
        draw_line(img, p, bottom, p, bottom - 3, kInk);
      }
  for (double t : xt) {
    draw_line(img, px(t), top, px(t), bottom, kGrid);
    draw_line(img, px(t), bottom, px(t), bottom + 3, kInk);
    const std::string l = ax.label(t);
    draw_text(img, px(t) - text_width(l) / 2, bottom + 6, l, kInk);
  }
  for (double t : yt) {
    draw_line(img, left, py(t), right, py(t), kGrid);
    draw_line(img, left - 3, py(t), left, py(t), kInk);
    const std::string l = ay.label(t);
    draw_text(img, left - 6 - text_width(l), py(t) - 3, l, kInk);
  }
  draw_line(img, left, top, right, top, kInk);
  draw_line(img, left, bottom, right, bottom, kInk);
  draw_line(img, left, top, left, bottom, kInk);
  draw_line(img, right, top, right, bottom, kInk);
  draw_text(img, (left + right - text_width(x_label)) / 2, H - 10 - 7, x_label, kInk);
  draw_text_up(img, 10, (top + bottom + text_width(y_label)) / 2, y_label, kInk);
  if (empty) draw_text(img, (left + right - text_width("no data", 2)) / 2, (top + bottom) / 2 - 7, "no data", kGrey, 2);

  // Data, then the legend.
  for (std::size_t k = 0; k < series.size(); ++k) {
    const Series& s = series[k];
    const Colour c = series_colour(k);
    const std::size_t n = std::min(s.x.size(), s.y.size());
    auto point = [&](std::size_t i) { return std::array<int, 2>{px(log_x ? std::log10(s.x[i]) : s.x[i]), py(s.y[i])}; };
    for (std::size_t i = 1; i < n; ++i) {
      if (!valid(s, i - 1) || !valid(s, i)) continue;
      const auto a = point(i - 1), b = point(i);
      for (int o = 0; o < 3; ++o) draw_line(img, a[0] + (o == 1), a[1] + (o == 2), b[0] + (o == 1), b[1] + (o == 2), c);
    }
    for (std::size_t i = 0; i < n; ++i)
      if (valid(s, i)) draw_marker(img, point(i)[0], point(i)[1], int(k), c);
  }
  if (legend_w) {
    const int lx = right + 12, ly = top, rows = int(series.size());
    fill_rect(img, lx, ly, lx + legend_w - 1, ly + 8 + 14 * rows, Colour{255, 255, 255});
    draw_line(img, lx, ly, lx + legend_w - 1, ly, kGrid);
    draw_line(img, lx, ly + 8 + 14 * rows, lx + legend_w - 1, ly + 8 + 14 * rows, kGrid);
    draw_line(img, lx, ly, lx, ly + 8 + 14 * rows, kGrid);
    draw_line(img, lx + legend_w - 1, ly, lx + legend_w - 1, ly + 8 + 14 * rows, kGrid);
    for (int k = 0; k < rows; ++k) {
      const Colour c = series_colour(std::size_t(k));
      const int cy = ly + 11 + 14 * k;
      draw_line(img, lx + 6, cy, lx + 30, cy, c);
      draw_line(img, lx + 6, cy + 1, lx + 30, cy + 1, c);
      draw_marker(img, lx + 18, cy, k, c);
      draw_text(img, lx + 38, cy - 3, series[std::size_t(k)].name, c);
    }
  }
  return img;
}

}  // namespace c2f::plot
