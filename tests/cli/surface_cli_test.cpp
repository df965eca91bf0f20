// `anatomesh surface` end to end on a phantom with an analytic answer.
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <string>

using namespace anatomesh;

TEST(SurfaceCli, LabelMethodsGiveClosedSurfacesNearTheAnalyticVolume) {
  const auto dir = test::scratch_dir("surface_cli");
  const std::string img = (dir / "s.nii.gz").string(), lab = (dir / "l.nii.gz").string();
  auto r = test::run_cli("phantom sphere '" + img + "' --size 40 --spacing 1,1,1.5 --labels '" +
                         lab + "' --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const double V = nlohmann::json::parse(r.out)["objects"][0]["volume_mm3"].get<double>();
  for (const std::string method : {"mc", "cuberille", "dual"}) {
    const std::string out = (dir / (method + ".vtp")).string();
    r = test::run_cli("surface '" + lab + "' '" + out + "' --label 1 --method " + method +
                      " --json");
    ASSERT_EQ(r.exit_code, 0) << method << ": " << r.err;
    const auto m = nlohmann::json::parse(r.out)["metrics"];
    EXPECT_TRUE(m["closed"].get<bool>()) << method;
    EXPECT_EQ(m["genus"].get<int>(), 0) << method;
    EXPECT_NEAR(m["volume_mm3"].get<double>(), V, 0.05 * V) << method;
  }
  // Voxel methods need a label input.
  r = test::run_cli("surface '" + img + "' '" + (dir / "x.vtp").string() + "' --method dual");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--method dual"), std::string::npos) << r.err;
}
