#include "tandem/metrics/path.hpp"

#include <gtest/gtest.h>

#include "tandem/core/error.hpp"

namespace tandem {
namespace {

TEST(PathLength, HandWorked) {
  Eigen::MatrixXd x(4, 3);
  x << 0, 0, 0,          //
      0.03, 0.04, 0,     // 5 cm
      0.03, 0.04, 0.01,  // 1 cm
      0.03, 0.04, 0.01;  // still
  EXPECT_NEAR(path_length(x), 0.06, 1e-15);
  EXPECT_EQ(path_length(Eigen::MatrixXd::Zero(1, 3)), 0.0);
  EXPECT_THROW((void)path_length(Eigen::MatrixXd::Zero(3, 2)), DataError);
  x(1, 1) = std::nan("");
  EXPECT_THROW((void)path_length(x), DataError);
}

}  // namespace
}  // namespace tandem
