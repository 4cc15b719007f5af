#include "domain/messages.h"

#include <algorithm>
#include <atomic>
#include <climits>
#include <cstring>
#include <stdexcept>
#include <string>

namespace banyan::domain {

namespace {
std::atomic<std::size_t> piece_bytes{std::size_t(1) << 30};
}  // namespace

std::size_t message_piece_bytes() { return piece_bytes.load(std::memory_order_relaxed); }

void set_message_piece_bytes(std::size_t bytes) {
  if (bytes < 1 || bytes > std::size_t(INT_MAX))
    throw std::invalid_argument("message pieces of " + std::to_string(bytes) + " bytes: 1 to 2^31 - 1");
  piece_bytes.store(bytes, std::memory_order_relaxed);
}

void send_in_pieces(const std::byte* data, std::size_t size, int rank, int tag, MPI_Comm comm,
                    std::vector<MPI_Request>& requests) {
  const std::size_t piece = message_piece_bytes();
  for (std::size_t first = 0;; first += piece) {
    const std::size_t n = std::min(piece, size - first);
    requests.emplace_back();
    MPI_Isend(data + first, int(n), MPI_BYTE, rank, tag, comm, &requests.back());
    if (n < piece) break;
  }
}

MessageBuffer receive_in_pieces(int rank, int tag, MPI_Comm comm, double* waited) {
  const std::size_t piece = message_piece_bytes();
  auto next = [&] {
    MPI_Status status;
    const double t0 = MPI_Wtime();
    MPI_Probe(rank, tag, comm, &status);
    if (waited) *waited += MPI_Wtime() - t0;
    int bytes = 0;
    MPI_Get_count(&status, MPI_BYTE, &bytes);
    MessageBuffer in(static_cast<std::size_t>(bytes));
    MPI_Recv(in.data(), bytes, MPI_BYTE, rank, tag, comm, MPI_STATUS_IGNORE);
    return in;
  };
  MessageBuffer first = next();
  if (first.size() < piece) return first;
  // More than one piece: their total is known once the short one is in.
  std::vector<MessageBuffer> pieces;
  std::size_t total = first.size();
  pieces.push_back(std::move(first));
  do {
    pieces.push_back(next());
    total += pieces.back().size();
  } while (pieces.back().size() == piece);
  MessageBuffer whole(total);
  std::size_t at = 0;
  for (auto& p : pieces) {
    std::memcpy(whole.data() + at, p.data(), p.size());
    at += p.size();
    p = MessageBuffer();
  }
  return whole;
}

}  // namespace banyan::domain
