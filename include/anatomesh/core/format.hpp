#pragma once
/// \file
/// Numbers for text output: a user never sees "-0" (a coordinate of 0 negated by the RAS→LPS
/// flip is −0 in IEEE arithmetic, and `{:.6f}` prints −1e-17 as "-0.000000").

namespace anatomesh {

/// `v`, with −0 mapped to +0, and, when `decimals` ≥ 0, every value that rounds to zero at that
/// many decimals (|v| < ½·10^−decimals) mapped to +0 as well. NaN and infinities pass unchanged.
double display_value(double v, int decimals = -1);

} // namespace anatomesh
