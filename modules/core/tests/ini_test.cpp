#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "orbis/core/Error.h"
#include "orbis/core/Ini.h"

using namespace orbis::core;
namespace fs = std::filesystem;

namespace {
fs::path tempDir() {
  fs::path d = fs::temp_directory_path() / ("orbis_ini_test_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}
void writeFile(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }
}  // namespace

TEST(Ini, KeepsFileOrderAndLines) {
  auto doc = IniDocument::parse("[zeta]\na = 1\n\n[alpha]\nb = two ; comment\nc = x // note\n",
                                "mem.ini");
  ASSERT_EQ(doc.sections().size(), 2u);
  EXPECT_EQ(doc.sections()[0].name, "zeta");  // not sorted alphabetically
  const IniEntry* b = doc.section("alpha")->find("b");
  ASSERT_TRUE(b);
  EXPECT_EQ(b->value, "two");  // trailing comment stripped
  EXPECT_EQ(b->line, 5);
  EXPECT_EQ(doc.section("alpha")->find("c")->value, "x");
}

TEST(Ini, IncludeAndEnvAndDefine) {
  const fs::path d = tempDir();
  writeFile(d / "inc.ini", "[inc]\nz = 3\n");
  writeFile(d / "main.ini", "@include inc.ini\n[a]\n@define N 5\nx = ${N}\ny = $env{ORBIS_INI_TEST}\n");
  ::setenv("ORBIS_INI_TEST", "hello", 1);
  auto doc = IniDocument::loadFile((d / "main.ini").string());
  ASSERT_TRUE(doc.section("inc"));
  EXPECT_EQ(doc.section("inc")->find("z")->value, "3");
  EXPECT_EQ(doc.section("inc")->find("z")->line, 2);
  EXPECT_NE(doc.section("inc")->find("z")->file.find("inc.ini"), std::string::npos);
  EXPECT_EQ(doc.section("a")->find("x")->value, "5");
  EXPECT_EQ(doc.section("a")->find("x")->line, 4);
  EXPECT_EQ(doc.section("a")->find("y")->value, "hello");
  fs::remove_all(d);
}

TEST(Ini, IncludeCycleIsAnError) {
  const fs::path d = tempDir();
  writeFile(d / "a.ini", "@include b.ini\n");
  writeFile(d / "b.ini", "@include a.ini\n");
  EXPECT_THROW(IniDocument::loadFile((d / "a.ini").string()), ConfigError);
  fs::remove_all(d);
}

TEST(Ini, SyntaxErrorsNameTheLine) {
  try {
    IniDocument::parse("[a]\nx = 1\nthis is not a key\n", "bad.ini");
    FAIL() << "no throw";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.ini:3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(IniDocument::parse("x = 1\n", "nosection.ini"), ConfigError);
  EXPECT_THROW(IniDocument::parse("[a\n", "brk.ini"), ConfigError);
  EXPECT_THROW(IniDocument::loadFile("/nonexistent/orbis.ini"), ConfigError);
}

TEST(Ini, SetAndMergeOverride) {
  auto a = IniDocument::parse("[s]\nk = 1\n", "a");
  auto b = IniDocument::parse("[s]\nk = 2\nj = 3\n[t]\nm = 4\n", "b");
  a.merge(b);
  EXPECT_EQ(a.section("s")->find("k")->value, "2");
  EXPECT_EQ(a.section("t")->find("m")->value, "4");
  a.set("s", "k", "9");
  EXPECT_EQ(a.section("s")->find("k")->value, "9");
}

TEST(Ini, AKeySetTwiceInOneFileIsAnErrorButMayOverrideAnInclude) {
  try {
    IniDocument::parse("[a]\nx = 1\ny = 2\nx = 3\n", "twice.ini");
    FAIL() << "no throw";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("twice.ini:4: [a] x is set twice (first at line 2)"), std::string::npos) << e.what();
  }
  const fs::path d = tempDir();
  writeFile(d / "base.ini", "[a]\nx = 1\n");
  writeFile(d / "mine.ini", "@include base.ini\n[a]\nx = 2\n");
  EXPECT_EQ(IniDocument::loadFile((d / "mine.ini").string()).section("a")->find("x")->value, "2");
  fs::remove_all(d);
}

TEST(Ini, ByteOrderMarkBinaryAndHugeInput) {
  // A UTF-8 BOM (Notepad) is not part of the first section name.
  const auto doc = IniDocument::parse("\xEF\xBB\xBF[a]\nx = 1\n", "bom.ini");
  ASSERT_TRUE(doc.section("a"));
  EXPECT_EQ(doc.section("a")->find("x")->value, "1");
  // Binary input: one short message, not the bytes.
  std::string binary = "[a]\n";
  for (int i = 0; i < 5000; ++i) binary += static_cast<char>(i % 256);
  try {
    IniDocument::parse(binary, "image.png");
    FAIL() << "no throw";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("image.png: binary data"), std::string::npos) << e.what();
    EXPECT_LT(std::string(e.what()).size(), 200u);
  }
  // Control bytes without NUL and a very long bad line: escaped and cut.
  try {
    IniDocument::parse("[a]\n\x1b[31m" + std::string(100000, 'z') + "\n", "ctl.ini");
    FAIL() << "no throw";
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("ctl.ini:2"), std::string::npos) << what;
    EXPECT_NE(what.find("\\x1b"), std::string::npos) << what;
    EXPECT_LT(what.size(), 200u);
  }
  EXPECT_THROW(IniDocument::parse("[a]\n; " + std::string(2 << 20, 'c') + "\n", "big.ini"), ConfigError);
}
