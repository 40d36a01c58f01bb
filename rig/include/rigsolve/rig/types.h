// Eigen aliases shared by every rigsolve module, templated on the scalar so that ceres::Jet flows through.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace rigsolve {

template <typename T> using Vector3 = Eigen::Matrix<T, 3, 1>;
template <typename T> using Vector4 = Eigen::Matrix<T, 4, 1>;
template <typename T> using Matrix3 = Eigen::Matrix<T, 3, 3>;
template <typename T> using Matrix4 = Eigen::Matrix<T, 4, 4>;
template <typename T> using Quaternion = Eigen::Quaternion<T>;
// A 3x4 affine map (a general linear part plus translation). Model-space joint transforms and skinning
// matrices use it because glTF allows non-uniform scale, whose products are not TRS any more.
template <typename T> using Affine3 = Eigen::Transform<T, 3, Eigen::AffineCompact>;

// Row-major V x 3 arrays, the layout of glTF vertex buffers and numpy (V, 3) arrays.
using Points3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Points3f = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;

}  // namespace rigsolve
