// gtest on the Eigen-only safety geometry (no ros::init): closed-form cases, and the shared vectors in
// test/safety_vectors.json that test/test_safety.py checks against the Python reference.
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "lics/safety_check.hpp"

namespace {

// ---- a minimal JSON reader (objects, arrays, numbers, strings, true/false/null): test-only, no extra deps ----
struct Json {
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject } type = Type::kNull;
  bool boolean = false;
  double number = 0.0;
  std::string string;
  std::vector<Json> array;
  std::map<std::string, Json> object;

  bool has(const std::string& key) const { return type == Type::kObject && object.count(key) > 0; }
  const Json& operator[](const std::string& key) const {
    const auto it = object.find(key);
    if (type != Type::kObject || it == object.end()) throw std::runtime_error("JSON: missing key '" + key + "'");
    return it->second;
  }
  double num() const {
    if (type != Type::kNumber) throw std::runtime_error("JSON: expected a number");
    return number;
  }
};

class JsonParser {
 public:
  explicit JsonParser(std::string text) : s_(std::move(text)) {}

  Json parse() {
    Json v = value();
    ws();
    if (i_ != s_.size()) fail("trailing characters");
    return v;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error("JSON: " + what + " at offset " + std::to_string(i_));
  }
  void ws() {
    while (i_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
  }
  char peek() {
    ws();
    if (i_ >= s_.size()) fail("unexpected end");
    return s_[i_];
  }
  void expect(char c) {
    if (peek() != c) fail(std::string("expected '") + c + "'");
    ++i_;
  }
  bool literal(const char* word) {
    const std::string w(word);
    if (s_.compare(i_, w.size(), w) == 0) {
      i_ += w.size();
      return true;
    }
    return false;
  }
  Json value() {
    const char c = peek();
    Json v;
    if (c == '{') {
      v.type = Json::Type::kObject;
      ++i_;
      if (peek() == '}') {
        ++i_;
        return v;
      }
      while (true) {
        const std::string key = str();
        expect(':');
        v.object[key] = value();
        if (peek() == ',') {
          ++i_;
          continue;
        }
        expect('}');
        return v;
      }
    }
    if (c == '[') {
      v.type = Json::Type::kArray;
      ++i_;
      if (peek() == ']') {
        ++i_;
        return v;
      }
      while (true) {
        v.array.push_back(value());
        if (peek() == ',') {
          ++i_;
          continue;
        }
        expect(']');
        return v;
      }
    }
    if (c == '"') {
      v.type = Json::Type::kString;
      v.string = str();
      return v;
    }
    if (literal("true")) {
      v.type = Json::Type::kBool;
      v.boolean = true;
      return v;
    }
    if (literal("false")) {
      v.type = Json::Type::kBool;
      return v;
    }
    if (literal("null")) return v;
    v.type = Json::Type::kNumber;
    const char* begin = s_.c_str() + i_;
    char* end = nullptr;
    v.number = std::strtod(begin, &end);
    if (end == begin) fail("bad value");
    i_ += static_cast<size_t>(end - begin);
    return v;
  }
  std::string str() {
    expect('"');
    std::string out;
    while (i_ < s_.size() && s_[i_] != '"') {
      if (s_[i_] == '\\') {
        ++i_;
        if (i_ >= s_.size()) fail("bad escape");
        const char e = s_[i_];
        out += e == 'n' ? '\n' : e == 't' ? '\t' : e;  // \uXXXX is not used by the vector file
      } else {
        out += s_[i_];
      }
      ++i_;
    }
    if (i_ >= s_.size()) fail("unterminated string");
    ++i_;
    return out;
  }

  std::string s_;
  size_t i_ = 0;
};

Json loadVectors() {
  const std::string path = std::string(LICS_TEST_DIR) + "/safety_vectors.json";
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::stringstream buf;
  buf << in.rdbuf();
  return JsonParser(buf.str()).parse();
}

void applyConfig(const Json& j, lics::SafetyConfig* cfg) {
  const std::pair<const char*, double*> fields[] = {
      {"length", &cfg->length},         {"width", &cfg->width},
      {"margin", &cfg->margin},         {"horizon", &cfg->horizon},
      {"stop_ttc", &cfg->stop_ttc},     {"rotate_min_w", &cfg->rotate_min_w},
      {"backup_speed", &cfg->backup_speed}, {"backup_clearance", &cfg->backup_clearance},
      {"steer_range", &cfg->steer_range}, {"steer_step", &cfg->steer_step},
      {"max_range", &cfg->max_range},   {"min_valid_fraction", &cfg->min_valid_fraction},
  };
  size_t used = 0;
  for (const auto& f : fields) {
    if (j.has(f.first)) {
      *f.second = j[f.first].num();
      ++used;
    }
  }
  if (used != j.object.size()) throw std::runtime_error("vector config has a key the C++ SafetyConfig lacks");
}

lics::Points2 toPoints(const Json& arr) {
  lics::Points2 pts(2, static_cast<Eigen::Index>(arr.array.size()));
  for (size_t i = 0; i < arr.array.size(); ++i) {
    pts(0, static_cast<Eigen::Index>(i)) = arr.array[i].array.at(0).num();
    pts(1, static_cast<Eigen::Index>(i)) = arr.array[i].array.at(1).num();
  }
  return pts;
}

constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

TEST(SharedVectors, CppMatchesPythonReference) {
  const Json vectors = loadVectors();
  lics::SafetyConfig base;
  applyConfig(vectors["config"], &base);
  ASSERT_EQ(base.check(), "");
  const auto& cases = vectors["cases"].array;
  ASSERT_GT(cases.size(), 40u);
  std::map<std::string, int> verdicts;
  for (const Json& c : cases) {
    const std::string name = c["name"].string;
    lics::SafetyConfig cfg = base;
    if (c.has("config")) applyConfig(c["config"], &cfg);
    ASSERT_EQ(cfg.check(), "") << name;
    const lics::SafetyDecision d = lics::check(toPoints(c["points"]), c["v"].num(), c["w"].num(), cfg);
    const Json& e = c["expect"];
    EXPECT_EQ(std::string(lics::verdictName(d.verdict)), e["verdict"].string) << name;
    EXPECT_NEAR(d.v, e["v"].num(), 1e-9) << name;
    EXPECT_NEAR(d.w, e["w"].num(), 1e-9) << name;
    if (e["ttc"].type == Json::Type::kNull) {
      EXPECT_TRUE(std::isinf(d.ttc)) << name << ": ttc " << d.ttc;
    } else {
      EXPECT_NEAR(d.ttc, e["ttc"].num(), 1e-9) << name;
    }
    ++verdicts[lics::verdictName(d.verdict)];
  }
  EXPECT_EQ(verdicts.size(), 6u) << "every verdict appears in the vectors";
}

double rangeValue(const Json& v) {
  if (v.type == Json::Type::kString) {
    if (v.string == "nan") return std::numeric_limits<double>::quiet_NaN();
    if (v.string == "inf") return kInf;
    if (v.string == "-inf") return -kInf;
    throw std::runtime_error("bad range value " + v.string);
  }
  return v.num();
}

TEST(SharedVectors, ScanCasesMatchPythonReference) {
  const Json vectors = loadVectors();
  lics::SafetyConfig cfg;
  applyConfig(vectors["config"], &cfg);
  const auto& cases = vectors["scan_cases"].array;
  ASSERT_GE(cases.size(), 10u);
  std::map<std::string, lics::SafetyDecision> by_name;
  for (const Json& c : cases) {
    const std::string name = c["name"].string;
    const Json& scan = c["scan"];
    std::vector<float> ranges;  // float, as in sensor_msgs/LaserScan
    for (const Json& run : scan["ranges"].array) {
      const double value = rangeValue(run.array.at(0));
      for (int k = 0; k < static_cast<int>(run.array.at(1).num()); ++k) ranges.push_back(static_cast<float>(value));
    }
    const auto& mount = scan["mount"].array;
    const lics::ScanReturns ret =
        lics::scanReturns(ranges, scan["angle_min"].num(), scan["angle_increment"].num(), scan["range_min"].num(),
                          scan["range_max"].num(), mount.at(0).num(), mount.at(1).num(), mount.at(2).num(), cfg);
    const auto& monitor = c["monitor"].array;
    lics::BlindScanMonitor m(cfg.min_valid_fraction, static_cast<int>(monitor.at(0).num()), monitor.at(1).boolean);
    const bool blind = m.update(ret.valid, ret.beams);
    const lics::SafetyDecision d = lics::checkReturns(ret, c["v"].num(), c["w"].num(), blind, cfg);
    const Json& e = c["expect"];
    EXPECT_EQ(blind, e["blind"].boolean) << name;
    EXPECT_EQ(ret.valid, static_cast<int>(e["valid"].num())) << name;
    EXPECT_EQ(ret.invalid(), static_cast<int>(e["invalid"].num())) << name;
    EXPECT_EQ(std::string(lics::verdictName(d.verdict)), e["verdict"].string) << name;
    // Ranges are float32 here (as on the wire) and float64 in the Python reference: metres agree to ~1e-7.
    EXPECT_NEAR(d.v, e["v"].num(), 1e-6) << name;
    EXPECT_NEAR(d.w, e["w"].num(), 1e-6) << name;
    if (e["ttc"].type == Json::Type::kNull) {
      EXPECT_TRUE(std::isinf(d.ttc)) << name << ": ttc " << d.ttc;
    } else {
      EXPECT_NEAR(d.ttc, e["ttc"].num(), 1e-6) << name;
    }
    by_name[name] = d;
  }
  ASSERT_TRUE(by_name.count("scan_post_ahead") && by_name.count("scan_post_ahead_mirrored"));
  EXPECT_EQ(by_name["scan_post_ahead"].verdict, by_name["scan_post_ahead_mirrored"].verdict);
  EXPECT_NEAR(by_name["scan_post_ahead"].v, by_name["scan_post_ahead_mirrored"].v, 1e-6);
}

TEST(CollisionTime, LinearClosedForm) {
  lics::SafetyConfig cfg;
  cfg.margin = 0.0;  // half length 0.254, half width 0.215
  EXPECT_NEAR(lics::collisionTime({1.254, 0.1}, 1.0, 0.0, cfg), 1.0, 1e-12);
  EXPECT_NEAR(lics::collisionTime({1.254, 0.1}, 0.5, 0.0, cfg), 2.0, 1e-12);
  EXPECT_EQ(lics::collisionTime({1.254, 0.1}, -1.0, 0.0, cfg), kInf);
  EXPECT_EQ(lics::collisionTime({1.254, 0.216}, 1.0, 0.0, cfg), kInf);
  EXPECT_NEAR(lics::collisionTime({-0.754, 0.0}, -0.5, 0.0, cfg), 1.0, 1e-12);
  lics::Points2 pts(2, 2);
  pts << 1.254, 0.5, 0.1, 1.0;
  EXPECT_NEAR(lics::linearFreeDistance(pts, 1.0, cfg), 1.0, 1e-12);
  EXPECT_EQ(lics::linearFreeDistance(pts, -1.0, cfg), kInf);
}

TEST(CollisionTime, RadialMatchesSweptFootprint) {
  // Independent check: place the footprint along the arc every 0.1 ms and find the first pose containing p.
  lics::SafetyConfig cfg;
  const double a = cfg.halfLength(), b = cfg.halfWidth();
  const double v = 0.8, w = 1.3;
  const Eigen::Vector2d points[] = {{0.9, 0.4}, {0.5, 0.9}, {-0.2, 0.7}, {0.6, -0.1}, {1.5, 1.5}};
  for (const auto& p : points) {
    double brute = kInf;
    for (int k = 0; k <= 30000; ++k) {
      const double t = k * 1e-4, yaw = w * t, r = v / w;
      const double x = r * std::sin(yaw), y = r * (1.0 - std::cos(yaw));
      const double dx = p.x() - x, dy = p.y() - y;
      const double qx = std::cos(yaw) * dx + std::sin(yaw) * dy, qy = -std::sin(yaw) * dx + std::cos(yaw) * dy;
      if (std::abs(qx) <= a && std::abs(qy) <= b) {
        brute = t;
        break;
      }
    }
    const double t = lics::collisionTime(p, v, w, cfg);
    if (std::isinf(brute)) {
      EXPECT_GT(t, 3.0) << p.transpose();
    } else {
      EXPECT_NEAR(t, brute, 2e-4) << p.transpose();
    }
    EXPECT_EQ(lics::inRoi(p, v, w, cfg) || std::isinf(t), true) << "a point outside the ROI is never hit";
  }
}

TEST(Decision, Ladder) {
  lics::SafetyConfig cfg;
  cfg.steer_range = 0.0;  // one point ahead: every turn rate within 1 rad/s would escape it
  const double a = cfg.halfLength();
  lics::Points2 near(2, 1), blocked(2, 1);
  near << a + 0.3, 0.0;
  blocked << a + 0.1, 0.0;
  auto d = lics::check(near, 1.0, 0.0, cfg);
  EXPECT_EQ(d.verdict, lics::Verdict::kScaled);
  EXPECT_NEAR(d.v, 0.6, 1e-12);
  EXPECT_EQ(lics::check(blocked, 1.0, 0.0, cfg).verdict, lics::Verdict::kStop);
  d = lics::check(blocked, 1.0, 0.5, cfg);
  EXPECT_EQ(d.verdict, lics::Verdict::kRotate);
  EXPECT_EQ(d.w, 0.5);
  d = lics::check(blocked, std::nan(""), 0.0, cfg);
  EXPECT_EQ(d.verdict, lics::Verdict::kStop);
  EXPECT_EQ(d.v, 0.0);
  lics::Points2 with_nan(2, 1);
  with_nan << std::nan(""), 0.0;
  EXPECT_EQ(lics::check(with_nan, 1.0, 0.0, cfg).verdict, lics::Verdict::kPass);
}

TEST(Decision, SteerPicksTheNearestFreeArc) {
  lics::SafetyConfig cfg;
  lics::Points2 left(2, 1);
  left << 0.6, 0.2;  // ahead, a little left of the centre line: straight on hits it in 0.316 s
  auto d = lics::check(left, 1.0, 0.0, cfg);
  EXPECT_EQ(d.verdict, lics::Verdict::kSteer);
  EXPECT_EQ(d.v, 1.0);
  EXPECT_NEAR(d.w, -0.4, 1e-12);
  EXPECT_GE(lics::timeToCollision(left, 1.0, d.w, cfg), cfg.horizon);
  EXPECT_EQ(lics::check(left, 0.0, 0.5, cfg).verdict, lics::Verdict::kPass);
  cfg.steer_range = 0.0;
  EXPECT_EQ(lics::check(left, 1.0, 0.0, cfg).verdict, lics::Verdict::kScaled);
}

TEST(Config, CheckNamesTheBadValue) {
  lics::SafetyConfig cfg;
  EXPECT_EQ(cfg.check(), "");
  cfg.stop_ttc = 1.0;
  EXPECT_NE(cfg.check().find("stop_ttc"), std::string::npos);
  cfg = lics::SafetyConfig();
  cfg.width = -0.1;
  EXPECT_NE(cfg.check().find("width"), std::string::npos);
  cfg = lics::SafetyConfig();
  cfg.steer_step = 0.0;
  EXPECT_NE(cfg.check().find("steer_step"), std::string::npos);
  cfg = lics::SafetyConfig();
  cfg.max_range = 0.2;
  EXPECT_NE(cfg.check().find("max_range"), std::string::npos);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
