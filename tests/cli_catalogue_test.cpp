// The CLI bad-input catalogue (tests/cli/catalogue.json, format in
// docs/reliability.md): each case creates its input files, runs one
// `strapcal` command and checks the exit code, the exact first line of
// stderr and that no output file was left behind. One gtest per case.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "test_util.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct CatalogueCase {
  std::string name;
  json spec;
};

void PrintTo(const CatalogueCase& c, std::ostream* os) { *os << c.name; }

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t p = s.find(from); p != std::string::npos; p = s.find(from, p + to.size())) s.replace(p, from.size(), to);
  return s;
}

// Every tests/cli/*.json file (catalogue.json, and one per class of cases), in name order.
std::vector<CatalogueCase> LoadCatalogue() {
  std::vector<CatalogueCase> out;
  std::vector<fs::path> files;
  const fs::path dir = fs::path(STRAPCAL_SOURCE_DIR) / "tests" / "cli";
  if (!fs::is_directory(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    std::ifstream in(f);
    const json j = json::parse(in);
    for (const auto& c : j.at("cases")) out.push_back({c.at("name").get<std::string>(), c});
  }
  return out;
}

std::string Slurp(const fs::path& f) {
  std::ifstream in(f, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A file's content: a string, or {"text": prefix, "repeat": s, "times": n,
// "hex": "00ff..", "suffix": t}, or {"from": file in the case's directory,
// "scale_columns": [4, 5, 6], "factor": 1000} (a CSV with those 0-based
// columns multiplied, header kept), or {"from": a JSON file, "negate":
// ["gyro", "scale_factor"]} (that JSON with the numbers at the path negated),
// or {"from": a JSON file, "set": {"accel.status": "failed"}} (fields replaced).
std::string Content(const json& f, const std::string& dir) {
  if (f.is_string()) return f.get<std::string>();
  if (f.contains("from") && f.contains("negate")) {
    json j = json::parse(Slurp(fs::path(dir) / f.at("from").get<std::string>()));
    json* v = &j;
    for (const auto& key : f.at("negate")) v = &v->at(key.get<std::string>());
    for (auto& x : *v) x = -x.get<double>();
    return j.dump(1) + "\n";
  }
  if (f.contains("from") && f.contains("set")) {  // that JSON with fields replaced: {"accel.status": "failed"}
    json j = json::parse(Slurp(fs::path(dir) / f.at("from").get<std::string>()));
    for (const auto& [path, value] : f.at("set").items()) {
      json* v = &j;
      std::stringstream keys(path);
      for (std::string k; std::getline(keys, k, '.');) v = &(*v)[k];
      *v = value;
    }
    return j.dump(1) + "\n";
  }
  if (f.contains("from")) {
    std::stringstream in(Slurp(fs::path(dir) / f.at("from").get<std::string>()));
    std::string line, out;
    const auto cols = f.value("scale_columns", std::vector<int>{});
    const double factor = f.value("factor", 1.0);
    for (bool header = true; std::getline(in, line); header = false) {
      if (!header) {
        std::vector<std::string> v;
        std::stringstream ls(line);
        for (std::string x; std::getline(ls, x, ',');) v.push_back(x);
        for (int c : cols) v.at(c) = std::to_string(std::stod(v.at(c)) * factor);
        line.clear();
        for (std::size_t i = 0; i < v.size(); ++i) line += (i ? "," : "") + v[i];
      }
      out += line + "\n";
    }
    return out;
  }
  std::string s = f.value("text", "");
  if (f.contains("repeat"))
    for (int i = 0, n = f.at("times").get<int>(); i < n; ++i) s += f.at("repeat").get<std::string>();
  if (f.contains("hex")) {
    const std::string h = f.at("hex").get<std::string>();
    for (std::size_t i = 0; i + 1 < h.size(); i += 2) s += static_cast<char>(std::stoi(h.substr(i, 2), nullptr, 16));
  }
  s += f.value("suffix", "");
  return s;
}

class CliCatalogue : public ::testing::TestWithParam<CatalogueCase> {};

TEST_P(CliCatalogue, ExitsWithTheListedCodeAndFirstStderrLineAndLeavesNoOutput) {
  const json& c = GetParam().spec;
  SCOPED_TRACE(c.value("story", ""));
  const std::string dir = strapcal::test::TempDir("cli_" + GetParam().name);
  auto expand = [&](const std::string& s) { return Replace(s, "{dir}", dir); };
  auto write = [&](const json& files) {
    for (const auto& [rel, content] : files.items()) {
      const fs::path p = fs::path(dir) / rel;
      fs::create_directories(p.parent_path());
      const std::string text = Content(content, dir);
      std::ofstream(p, std::ios::binary) << text;
    }
  };
  // "files", then the "setup" commands (must succeed), then "replace" (files
  // that overwrite what setup wrote).
  write(c.value("files", json::object()));
  const json setup = c.value("setup", json::array());
  for (const auto& cmd : setup) {
    const auto r = strapcal::test::RunCli(expand(cmd.get<std::string>()));
    ASSERT_EQ(r.exit_code, 0) << "setup failed: " << cmd << "\n" << r.err;
  }
  write(c.value("replace", json::object()));
  const auto r = strapcal::test::RunCli(expand(c.at("args").get<std::string>()));
  if (std::getenv("STRAPCAL_CATALOGUE_PRINT"))  // to write a new case: prints what the command did
    std::printf("CATALOGUE %s\t%d\t%s\n", GetParam().name.c_str(), r.exit_code,
                Replace(r.err.substr(0, r.err.find('\n')), dir, "{dir}").c_str());
  EXPECT_EQ(r.exit_code, c.at("exit").get<int>()) << r.err;
  const std::string first = r.err.substr(0, r.err.find('\n'));
  if (c.contains("stderr_prefix"))  // for messages with numbers that differ in the last digit between compilers
    EXPECT_EQ(first.substr(0, expand(c["stderr_prefix"].get<std::string>()).size()),
              expand(c["stderr_prefix"].get<std::string>()));
  else
    EXPECT_EQ(first, expand(c.at("stderr").get<std::string>()));
  const json absent = c.value("absent", json::array());
  for (const auto& a : absent) {
    EXPECT_FALSE(fs::exists(fs::path(dir) / a.get<std::string>())) << a << " exists after the command";
  }
  // No temporary file is ever left behind, wherever the command wrote.
  for (const auto& e : fs::recursive_directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
  const json kept = c.value("kept", json::object());
  for (const auto& k : kept.items()) {
    EXPECT_EQ(Slurp(fs::path(dir) / k.key()), k.value().get<std::string>()) << k.key() << " was changed";
  }
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Catalogue, CliCatalogue, ::testing::ValuesIn(LoadCatalogue()),
                         [](const ::testing::TestParamInfo<CatalogueCase>& i) { return i.param.name; });

TEST(CliCatalogueFile, ListsAtLeastTwentyCasesWithUniqueNames) {
  const auto cases = LoadCatalogue();
  EXPECT_GE(cases.size(), 20u);
  std::set<std::string> names;
  for (const auto& c : cases) EXPECT_TRUE(names.insert(c.name).second) << c.name << " is listed twice";
}

}  // namespace
