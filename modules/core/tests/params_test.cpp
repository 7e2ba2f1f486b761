#include <gtest/gtest.h>

#include "orbis/core/Error.h"
#include "orbis/core/Params.h"

using namespace orbis::core;

namespace {
struct DemoParams : ParamsBase<DemoParams> {
  double max_angle_deg = 10.0;
  int num_levels = 8;
  bool enabled = true;
  std::string mode = "se3";
  double lo_m = 1.0, hi_m = 2.0;
  std::string section() const override { return "demo"; }
  std::string description() const override { return "A demo section"; }
  void describe(ParamTable& t) override {
    t.add("max_angle_deg", max_angle_deg, "largest angle").range(0.0, 180.0);
    t.add("num_levels", num_levels, "pyramid levels").min(1);
    t.add("enabled", enabled, "on/off");
    t.add("mode", mode, "alignment").oneOf({"se3", "sim3", "none"});
    t.add("lo_m", lo_m, "lower");
    t.add("hi_m", hi_m, "upper");
  }
  void checkConsistency(std::vector<std::string>& problems) const override {
    if (lo_m > hi_m) problems.push_back("lo_m must not exceed hi_m");
  }
};
}  // namespace

TEST(Params, LoadsValuesAndKeepsDefaults) {
  DemoParams p;
  p.load(IniDocument::parse("[demo]\nmax_angle_deg = 30\nenabled = no\n", "t.ini"));
  EXPECT_DOUBLE_EQ(p.max_angle_deg, 30.0);
  EXPECT_FALSE(p.enabled);
  EXPECT_EQ(p.num_levels, 8);
  EXPECT_TRUE(p.isValid(nullptr));
}

TEST(Params, UnknownKeySuggests) {
  DemoParams p;
  try {
    p.load(IniDocument::parse("[demo]\n\nmax_angle_dg = 30\n", "t.ini"));
    FAIL();
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("t.ini:3"), std::string::npos) << m;
    EXPECT_NE(m.find("did you mean 'max_angle_deg'"), std::string::npos) << m;
  }
}

TEST(Params, BadNumberNamesKeyAndValue) {
  DemoParams p;
  try {
    p.load(IniDocument::parse("[demo]\nnum_levels = 8.5\n", "t.ini"));
    FAIL();
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("num_levels = '8.5'"), std::string::npos) << m;
  }
}

TEST(Params, ValidationListsEveryProblemWithBound) {
  DemoParams p;
  p.load(IniDocument::parse("[demo]\nmax_angle_deg = 200\nnum_levels = 0\nmode = sim\nlo_m = 5\n",
                            "v.ini"));
  std::string err;
  EXPECT_FALSE(p.isValid(&err));
  EXPECT_NE(err.find("v.ini:2: [demo] max_angle_deg = 200: must be <= 180"), std::string::npos)
      << err;
  EXPECT_NE(err.find("num_levels = 0: must be >= 1"), std::string::npos) << err;
  EXPECT_NE(err.find("mode = sim: must be one of {se3, sim3, none}"), std::string::npos) << err;
  EXPECT_NE(err.find("lo_m must not exceed hi_m"), std::string::npos) << err;
  EXPECT_THROW(p.validate(), ConfigError);
}

TEST(Params, SaveLoadRoundTrip) {
  DemoParams a;
  a.max_angle_deg = 12.25;
  a.mode = "sim3";
  a.num_levels = 3;
  const std::string text = a.toIni();
  EXPECT_NE(text.find("; largest angle [>= 0, <= 180]"), std::string::npos) << text;
  DemoParams b;
  b.load(IniDocument::parse(text, "saved.ini"));
  EXPECT_DOUBLE_EQ(b.max_angle_deg, 12.25);
  EXPECT_EQ(b.mode, "sim3");
  EXPECT_EQ(b.num_levels, 3);
}

TEST(Params, SchemaRejectsUnknownSection) {
  ConfigSchema schema;
  schema.add<DemoParams>();
  try {
    schema.checkSections(IniDocument::parse("[dem]\nx=1\n", "s.ini"));
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("did you mean 'demo'"), std::string::npos);
  }
  EXPECT_NE(schema.defaultsIni().find("[demo]"), std::string::npos);
  EXPECT_THROW(schema.defaultsIni("nope"), ConfigError);
  EXPECT_THROW(schema.checkDocument(IniDocument::parse("[demo]\nnum_levels=-1\n", "s.ini")),
               ConfigError);
}

TEST(Params, InfinityIsNeverASetting) {
  // lo_m has no bound at all and max_angle_deg only bounds; neither takes inf.
  for (const char* text : {"[demo]\nlo_m = inf\n", "[demo]\nhi_m = -inf\n", "[demo]\nmax_angle_deg = inf\n"}) {
    DemoParams p;
    p.load(IniDocument::parse(text, "inf.ini"));
    std::string err;
    EXPECT_FALSE(p.isValid(&err)) << text;
    EXPECT_NE(err.find("must be finite"), std::string::npos) << err;
  }
}
