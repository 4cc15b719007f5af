#include "domain/top_exchange.h"

#include <climits>
#include <cstring>
#include <stdexcept>
#include <string>

#include "base/byte_io.h"
#include "domain/messages.h"

namespace banyan::domain {

namespace {

constexpr int kTagWhole = 7301;

/// Appends record (top, bytes) framing: the top cell, the payload's length, the payload.
struct Framed {
  std::vector<std::byte> bytes;
  template <class Pack>
  bool add(std::size_t top, Pack&& pack) {
    const std::size_t head = bytes.size();
    put_bytes(bytes, std::uint64_t(top));
    put_bytes(bytes, std::uint64_t(0));
    const std::size_t start = bytes.size();
    if (!pack(bytes)) {
      bytes.resize(head);
      return false;
    }
    const std::uint64_t length = bytes.size() - start;
    std::memcpy(bytes.data() + head + sizeof(std::uint64_t), &length, sizeof length);
    return true;
  }
};

/// Calls take(top, payload) for each record of a framed buffer.
template <class Take>
void for_each_record(std::span<const std::byte> in, std::size_t top_cells, const char* what, Take&& take) {
  while (!in.empty()) {
    const auto top = take_bytes<std::uint64_t>(in, what);
    const auto length = take_bytes<std::uint64_t>(in, what);
    if (top >= top_cells || length > in.size())
      throw std::runtime_error(std::string(what) + ": a record names top cell " + std::to_string(top) + " of " +
                               std::to_string(top_cells) + " or runs past the message");
    take(std::size_t(top), in.first(std::size_t(length)));
    in = in.subspan(std::size_t(length));
  }
}

int checked_int(std::size_t n, const char* what) {
  if (n > std::size_t(INT_MAX)) throw std::runtime_error(std::string(what) + " exceeds what one MPI message holds");
  return int(n);
}

}  // namespace

TopExchangeReport exchange_top_cell_data(TopCellData& data, std::span<const std::int32_t> owner, MPI_Comm comm) {
  int rank = 0, ranks = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &ranks);
  TopExchangeReport report;
  data.begin_exchange();
  const std::size_t ntop = owner.size();
  const auto nranks = std::size_t(ranks);

  // 1. Summaries of the local top cells, to every rank.
  Framed mine;
  std::vector<char> has_summary(ntop, 0);
  for (std::size_t t = 0; t < ntop; ++t)
    if (owner[t] == rank)
      has_summary[t] = mine.add(t, [&](std::vector<std::byte>& out) { return data.pack_summary(t, out); });
  const int my_bytes = checked_int(mine.bytes.size(), "the top cells' summaries");
  std::vector<int> counts(nranks), displs(nranks);
  MPI_Allgather(&my_bytes, 1, MPI_INT, counts.data(), 1, MPI_INT, comm);
  std::size_t total = 0;
  for (int r = 0; r < ranks; ++r) displs[std::size_t(r)] = checked_int(total, "the summaries"), total += std::size_t(counts[std::size_t(r)]);
  checked_int(total, "the summaries of every rank");
  std::vector<std::byte> all(total);
  const double t0 = MPI_Wtime();
  MPI_Allgatherv(mine.bytes.data(), my_bytes, MPI_BYTE, all.data(), counts.data(), displs.data(), MPI_BYTE, comm);
  report.waited += MPI_Wtime() - t0;
  report.bytes_sent += mine.bytes.size() * std::size_t(ranks - 1);
  for (int r = 0; r < ranks; ++r) {
    if (r == rank) continue;
    const std::span<const std::byte> part(all.data() + displs[std::size_t(r)], std::size_t(counts[std::size_t(r)]));
    for_each_record(part, ntop, "a top-cell summary", [&](std::size_t t, std::span<const std::byte> payload) {
      if (owner[t] != r)
        throw std::runtime_error("rank " + std::to_string(r) + " sent the summary of top cell " + std::to_string(t) +
                                 ", which it does not own");
      has_summary[t] = 1;
      data.unpack_summary(t, payload);
      ++report.summaries;
    });
  }

  // 2. Whole cells: what each rank's cells need of this rank's, and this rank's of theirs.
  std::vector<std::vector<std::size_t>> tops_of(nranks);
  for (std::size_t t = 0; t < ntop; ++t)
    if (has_summary[t]) tops_of[std::size_t(owner[t])].push_back(t);
  std::vector<std::function<bool(std::size_t)>> need_of(nranks);
  for (int r = 0; r < ranks; ++r) need_of[std::size_t(r)] = data.needed_by(tops_of[std::size_t(r)]);
  auto needed_by = [&](std::size_t source, int target_rank) { return need_of[std::size_t(target_rank)](source); };
  std::vector<Framed> out(nranks);
  std::vector<MPI_Request> requests;
  for (int q = 0; q < ranks; ++q) {
    if (q == rank) continue;
    for (std::size_t c : tops_of[std::size_t(rank)])
      if (needed_by(c, q)) {
        out[std::size_t(q)].add(c, [&](std::vector<std::byte>& b) { return data.pack_whole(c, b), true; });
        ++report.cells_sent;
      }
    if (out[std::size_t(q)].bytes.empty()) continue;
    send_in_pieces(out[std::size_t(q)].bytes.data(), out[std::size_t(q)].bytes.size(), q, kTagWhole, comm, requests);
    report.bytes_sent += out[std::size_t(q)].bytes.size();
  }
  for (int p = 0; p < ranks; ++p) {
    if (p == rank) continue;
    std::vector<std::size_t> expected;
    for (std::size_t c : tops_of[std::size_t(p)])
      if (needed_by(c, rank)) expected.push_back(c);
    if (expected.empty()) continue;
    const MessageBuffer message = receive_in_pieces(p, kTagWhole, comm, &report.waited);
    const std::span<const std::byte> in(message.data(), message.size());
    std::size_t k = 0;
    for_each_record(in, ntop, "a top-cell message", [&](std::size_t t, std::span<const std::byte> payload) {
      if (k >= expected.size() || expected[k] != t)
        throw std::runtime_error("rank " + std::to_string(p) + " sent top cell " + std::to_string(t) +
                                 " whole, which this rank did not expect");
      data.unpack_whole(t, payload);
      ++k, ++report.cells_received;
    });
    if (k != expected.size())
      throw std::runtime_error("rank " + std::to_string(p) + " sent " + std::to_string(k) + " of the " +
                               std::to_string(expected.size()) + " top cells this rank expected whole");
  }
  const double t2 = MPI_Wtime();
  MPI_Waitall(int(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
  report.waited += MPI_Wtime() - t2;
  return report;
}

}  // namespace banyan::domain
