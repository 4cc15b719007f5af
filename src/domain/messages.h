// Point-to-point messages between ranks of any size. MPI's int counts hold 2^31 bytes, which one
// rank's messages to another pass once it holds 10^7 particles or more (a rank a node of 128
// cores): a message goes as pieces of message_piece_bytes() on one tag, the last one shorter
// (empty when the size is a multiple). A message shorter than a piece is one MPI message. MPI
// keeps the order of the messages of one tag between two ranks, so the pieces arrive in order.
#pragma once

#include <mpi.h>

#include <cstddef>
#include <memory>
#include <vector>

namespace banyan::domain {

/// A message's bytes, not zeroed when allocated: the sender writes every byte before it is sent,
/// MPI every byte received (zeroing megabytes of each step's messages first was a cost of its
/// own, and of page faults).
class MessageBuffer {
 public:
  explicit MessageBuffer(std::size_t size = 0) : bytes_(new std::byte[size ? size : 1]), size_(size) {}
  std::byte* data() { return bytes_.get(); }
  const std::byte* data() const { return bytes_.get(); }
  std::size_t size() const { return size_; }

 private:
  std::unique_ptr<std::byte[]> bytes_;
  std::size_t size_ = 0;
};

/// The size of the pieces (1 GiB). Tests make it small to send many pieces. The setting is the
/// process's, for messages posted after it; every rank must use the same.
std::size_t message_piece_bytes();
/// Throws std::invalid_argument outside [1, 2^31 - 1].
void set_message_piece_bytes(std::size_t bytes);

/// Posts `size` bytes at `data` to `rank` on `tag` (one MPI_Isend a piece; their requests are
/// appended to `requests`). The bytes must stay until the requests complete.
void send_in_pieces(const std::byte* data, std::size_t size, int rank, int tag, MPI_Comm comm,
                    std::vector<MPI_Request>& requests);

/// Receives the next message of send_in_pieces from `rank` on `tag` whole (each piece's size
/// from MPI_Probe); the time spent waiting for the first piece is added to `waited` if given.
MessageBuffer receive_in_pieces(int rank, int tag, MPI_Comm comm, double* waited = nullptr);

}  // namespace banyan::domain
