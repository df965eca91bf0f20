// EM on the real T1 head of Debian's insighttoolkit5-examples inside its brain mask: three
// classes in intensity order that agree with ITK's own k-means classes shipped beside it.
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/segment/em.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <map>

using namespace anatomesh;

TEST(EmReal, T1InsideBrainMaskAgreesWithItkKmeansClasses) {
  const auto dir = anatomesh::test::itk_examples_dir();
  const auto t1 = dir / "KmeansTest_T1UCharRaw.nii.gz", brain = dir / "KmeansTest_T1RawSkullStrip.nii.gz",
             km = dir / "KmeansTest_T1KmeansPrelimSegmentation.nii.gz";
  for (const auto& p : {t1, brain, km})
    if (!std::filesystem::exists(p)) GTEST_SKIP() << p << " missing (insighttoolkit5-examples)";
  const Image<float> img = to_float(read_image(t1));
  const Image<float> mf = to_float(read_image(brain));
  const Image<float> ref = to_float(read_image(km));
  ASSERT_EQ(img.count(), mf.count());
  ASSERT_EQ(img.count(), ref.count());
  Image<std::uint8_t> mask(img.geometry(), 0);
  std::int64_t n = 0;
  for (std::int64_t i = 0; i < mask.count(); ++i) n += mask[i] = mf[i] != 0 && img[i] > 0;
  ASSERT_GT(n, 10000);
  const EmResult r = em_segment(img, &mask, {.classes = 3, .bias_smoothness_mm = 30});
  // Classes ordered by intensity, each a real share of the brain.
  ASSERT_EQ(r.classes.size(), 3u);
  EXPECT_LT(r.classes[0].mean * 1.1, r.classes[1].mean);
  EXPECT_LT(r.classes[1].mean * 1.05, r.classes[2].mean);
  std::map<int, std::int64_t> count;
  for (std::int64_t i = 0; i < mask.count(); ++i)
    if (mask[i]) ++count[r.labels[i]];
  for (int c = 1; c <= 3; ++c) EXPECT_GT(count[c], n / 20) << c;
  // ITK's k-means classes, ranked by their mean intensity inside the mask; our class c must
  // agree with the ITK class of the same rank on most voxels.
  std::map<int, std::pair<double, double>> stat; // label → (sum, count)
  for (std::int64_t i = 0; i < mask.count(); ++i)
    if (mask[i]) {
      auto& s = stat[static_cast<int>(ref[i])];
      s.first += img[i];
      s.second += 1;
    }
  std::vector<std::pair<double, int>> ranked;
  for (const auto& [l, s] : stat)
    if (s.second > n / 20) ranked.push_back({s.first / s.second, l});
  std::sort(ranked.begin(), ranked.end());
  ASSERT_GE(ranked.size(), 3u);
  ranked.erase(ranked.begin(), ranked.end() - 3); // the three brightest well-populated classes
  std::int64_t agree = 0, total = 0;
  for (std::int64_t i = 0; i < mask.count(); ++i) {
    if (!mask[i]) continue;
    int rank = -1;
    for (int k = 0; k < 3; ++k)
      if (static_cast<int>(ref[i]) == ranked[static_cast<std::size_t>(k)].second) rank = k;
    if (rank < 0) continue;
    ++total;
    agree += r.labels[i] == rank + 1;
  }
  EXPECT_GT(double(agree), 0.7 * double(total)) << agree << " / " << total;
  RecordProperty("agreement_with_itk_kmeans", std::to_string(double(agree) / double(total)));
}
