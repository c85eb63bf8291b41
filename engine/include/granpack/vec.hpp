#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <vector>

namespace granpack {
using Vec3 = Eigen::Vector3d;  // 3 doubles, no alignment requirement: safe in std::vector
using Vec3List = std::vector<Vec3>;
}  // namespace granpack
