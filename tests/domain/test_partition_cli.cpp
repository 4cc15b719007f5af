// banyan partition as a user runs it: help, a sweep over rank counts into a CSV, the error for
// more ranks than cells with particles.
#include <boost/test/unit_test.hpp>
#include <fstream>
#include <sstream>

#include "support/test_support.h"

using namespace banyan::testing;

namespace {
std::string run_banyan(const std::string& args, int& status) {
  std::string out;
  status = run_command(banyan_exe() + " " + args, &out);
  return out;
}
}  // namespace

BOOST_AUTO_TEST_CASE(partition_command_help) {
  int st;
  const auto out = run_banyan("partition --help", st);
  BOOST_TEST(st == 0);
  BOOST_TEST(out.find("usage: banyan partition") != std::string::npos, out);
  BOOST_TEST(run_banyan("--help", st).find("partition SCENE.yml") != std::string::npos);
  run_banyan("partition", st);
  BOOST_TEST(st == 2);
  run_banyan("partition " + source_path("inputs/evrard.yml").string() + " --ranks 2,x", st);
  BOOST_TEST(st == 2);
}

BOOST_AUTO_TEST_CASE(partition_command_writes_one_row_per_rank_count) {
  const auto dir = scratch_dir("partition_cli");
  const auto csv = dir / "evrard.csv";
  int st;
  const auto out = run_banyan(
      "partition " + source_path("inputs/evrard.yml").string() +
          " -P InitialConditions:n:5000 --ranks 1,2,3,8 --objective cut,volume --csv " + csv.string(),
      st);
  BOOST_TEST_REQUIRE(st == 0, out);
  std::ifstream f(csv);
  std::string line;
  std::vector<std::string> rows;
  while (std::getline(f, line))
    if (!line.empty() && line[0] != '#') rows.push_back(line);
  BOOST_TEST_REQUIRE(rows.size() == 9u, out);  // header, 4 rank counts x 2 objectives
  BOOST_TEST(rows[0].rfind("ranks,top_cells,nonempty_cells,method,objective,edge_cut,cut_fraction,imbalance,",
                           0) == 0);
  BOOST_TEST(rows[1].rfind("1,", 0) == 0);
  BOOST_TEST(rows[1].find(",single,cut,0,0,1.0000,") != std::string::npos, rows[1]);
  BOOST_TEST(rows[4].rfind("8,", 0) == 0);
  BOOST_TEST(rows[8].find(",kway,volume,") != std::string::npos, rows[8]);
  BOOST_TEST(
      (rows[4].find(",kway,") != std::string::npos || rows[4].find(",recursive,") != std::string::npos));
  // Columns: 18 in every row.
  for (const auto& r : rows) BOOST_TEST(std::count(r.begin(), r.end(), ',') == 17, r);
  BOOST_TEST(out.find("top grid") != std::string::npos, out);
}

BOOST_AUTO_TEST_CASE(partition_command_refuses_more_ranks_than_cells_with_particles) {
  int st;
  const auto out = run_banyan("partition " + source_path("inputs/evrard.yml").string() +
                                  " -P InitialConditions:n:2000 --ranks 2,100000",
                              st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(out.find("100000 ranks exceed the") != std::string::npos, out);
  BOOST_TEST(out.find("top cells holding particles") != std::string::npos, out);
}
