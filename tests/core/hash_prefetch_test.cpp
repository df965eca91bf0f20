// prefetch_sha256: sha256_file returns the background hash (checked against the FIPS 180-2 test
// vectors), and hashes anew once the file changed after the prefetch started.
#include "anatomesh/core/fs.hpp"
#include "anatomesh/core/hash_prefetch.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <fstream>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {
void spit(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << s;
}
} // namespace

TEST(HashPrefetch, GivesTheFilesHashAndHashesAgainAfterAChange) {
  const fs::path dir = test::scratch_dir("hash_prefetch");
  const fs::path f = dir / "abc.txt";
  spit(f, "abc");
  prefetch_sha256(f);
  prefetch_sha256(f); // a second prefetch of the same file is a no-op
  EXPECT_EQ(sha256_file(f), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_file(dir / "." / "abc.txt"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  spit(f, "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"); // size and time change
  EXPECT_EQ(sha256_file(f), "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  // A folder or a missing file is not prefetched (sha256_file reports as before).
  prefetch_sha256(dir);
  prefetch_sha256(dir / "missing");
  EXPECT_THROW(sha256_file(dir / "missing"), std::exception);
}
