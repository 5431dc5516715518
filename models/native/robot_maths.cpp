// The robot controllers' per-step maths at native speed (issue 30): LOCAL frame Jacobian (Pinocchio's
// compiled algorithms, the same code the Python bindings run), the damped inverse of eq. (10)'s J, the
// gripper twist (4) from its cached parts, the corrected camera law (6) with the joint-centring null-space
// term, and the uniform speed scale. The Python equations (models/shared_control.py) are the reference;
// this file has one implementation of each of them and the C interface models/native/__init__.py binds.
// The Pinocchio model is built here from the joint placements of the Python model (no URDF parser).
#if __has_include(<pinocchio/multibody/model.hpp>)   // Pinocchio 3's layout
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/multibody/data.hpp>
#else                                                 // Pinocchio 4's
#include <pinocchio/multibody.hpp>
#endif
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/frames.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <cmath>
#include <exception>
#include <stdexcept>
#include <string>

namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstRowMap = Eigen::Map<const RowMat>;

struct Arm {
    pinocchio::Model model;
    pinocchio::Data data;
    pinocchio::FrameIndex frame = 0;
    pinocchio::Data::Matrix6x J;       // the frame's Jacobian, kept (no allocation per step)
    double damping = 0.0, eps = 0.0;   // of the damped inverse (shared_control.MU_MAX, SINGULAR_EPS)
};

// J (6x6 here, rows [v; omega]) of the arm's frame at q, both in the frame itself (LOCAL).
Mat6 jacobian_local(Arm &arm, const double *q) {
    const Eigen::Map<const Eigen::VectorXd> qv(q, arm.model.nq);
    pinocchio::computeJointJacobians(arm.model, arm.data, qv);
    arm.J.setZero();
    pinocchio::getFrameJacobian(arm.model, arm.data, arm.frame, pinocchio::LOCAL, arm.J);
    return arm.J;
}

// shared_control.damped_inverse(J) @ twist: V diag(sigma / (sigma^2 + mu^2)) U^T twist with mu^2 = 0 while
// sigma_min >= eps, else damping^2 (1 - (sigma_min / eps)^2). The SVD (most of the Python path's cost) only
// where the damping may act: sigma_min > eps iff J^T J - eps^2 I is positive definite (a Cholesky
// factorization succeeds), and then the result is J^-1 twist (LU). Where the test's rounding may decide
// either way (sigma_min ~ eps), mu^2 ~ 0 and both give J^-1 twist.
Vec6 joint_velocities(const Mat6 &J, const Vec6 &twist, double damping, double eps) {
    if (!J.allFinite() || !twist.allFinite())       // the Python path's SVD fails on these too
        throw std::domain_error("a joint angle, pose estimate or operator command is not finite");
    if ((J.transpose() * J - eps * eps * Mat6::Identity()).llt().info() == Eigen::Success)
        return J.partialPivLu().solve(twist);
    const Eigen::JacobiSVD<Mat6> svd(J, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Vec6 &sigma = svd.singularValues();
    const double ratio = sigma(5) / eps;
    const double mu2 = sigma(5) >= eps ? 0.0 : damping * damping * (1.0 - ratio * ratio);
    Vec6 gains;
    for (int i = 0; i < 6; ++i) gains(i) = sigma(i) / (sigma(i) * sigma(i) + mu2);
    return svd.matrixV() * gains.cwiseProduct(svd.matrixU().transpose() * twist);
}

// shared_control.uniform_speed_scale: the largest factor in (0, 1] bringing every |qd_i| within its limit
// (a NaN ratio gives a NaN factor, as there).
double uniform_speed_scale(const Vec6 &qd, const double *limit) {
    double worst = -INFINITY;
    for (int i = 0; i < 6; ++i) {
        const double ratio = std::fabs(qd(i)) / limit[i];
        if (!(ratio <= worst)) worst = ratio;
        if (ratio != ratio) break;
    }
    return worst <= 1.0 ? 1.0 : 1.0 / worst;
}

template <int N> void store(const Eigen::Matrix<double, N, 1> &x, double *out) {
    for (int i = 0; i < N; ++i) out[i] = x(i);
}

// The joint rates of a twist through J, both scaled down together to the speed limits; outputs qd, v, w, scale.
void command(const Arm &arm, const Mat6 &J, Vec6 twist, const double *qd_limit, double *qd_out, double *v_out,
             double *w_out, double *scale_out) {
    Vec6 qd = joint_velocities(J, twist, arm.damping, arm.eps);
    const double scale = uniform_speed_scale(qd, qd_limit);
    if (scale != 1.0) {
        qd *= scale;
        twist *= scale;
    }
    store<6>(qd, qd_out);
    store<3>(twist.head<3>(), v_out);
    store<3>(twist.tail<3>(), w_out);
    *scale_out = scale;
}

thread_local std::string last_error;

template <class F> int guarded(F &&f) {
    try {
        f();
        return 0;
    } catch (const std::exception &e) {
        last_error = e.what();
    } catch (...) {
        last_error = "unknown C++ exception";
    }
    return -1;
}

}  // namespace

extern "C" {

// The buffers of one controller, all fixed for its lifetime (the unit's own arrays where they exist).
struct tc_gripper_io {
    const double *q, *lambda;      // q_G [6], lambda [4]
    const double *terms;           // k_G L_s^+ s_d [6], then N (5) row by row [6 x 4]
    const double *qd_limit;        // [6]
    double *qd, *v, *w, *scale;    // outputs: qd_G [6], v_G [3], w_G [3], the speed scale
};

struct tc_camera_io {
    const double *q, *v_G;         // q_C [6], v_G [3] (gripper frame)
    const double *terms;           // cR_G [3x3], L[2:, :3] [2x3], p [4], L^+ [6x4], I - L^+ L [6x6], row by row
    const double *p_d, *q_rest, *qd_limit;          // [4], [6], [6]
    double k_C, k_rest;
    int compensate_gripper, use_rest;               // corrected law (6); the joint-centring term on
    double *qd, *v, *w, *scale;                     // outputs: qd_C [6], v_C [3], w_C [3], the speed scale
};

#ifndef TC_SOURCE_DIGEST
#error "build with -DTC_SOURCE_DIGEST=\"<sha256 of this file>\" (fmus/builder/native_maths.py)"
#endif
// What this library was built from: models/native/__init__.py refuses a stale one.
__attribute__((visibility("default"))) const char *tc_source_digest(void) { return TC_SOURCE_DIGEST; }

__attribute__((visibility("default"))) const char *tc_last_error(void) { return last_error.c_str(); }

// An arm of revolute joints: axes[i] in {0, 1, 2} (X, Y, Z), parents[i] (0 = the base), placements[i] =
// the joint's placement in its parent (R row by row [9], then p [3]); one frame on joint frame_parent at
// frame_placement (same layout). damping, eps: of the damped inverse.
__attribute__((visibility("default"))) void *tc_arm_new(int njoints, const int *axes, const int *parents,
                                                        const double *placements, int frame_parent,
                                                        const double *frame_placement, double damping,
                                                        double eps) {
    Arm *arm = nullptr;
    const int rc = guarded([&] {
        auto se3 = [](const double *m) {
            return pinocchio::SE3(ConstRowMap(m, 3, 3), Eigen::Map<const Eigen::Vector3d>(m + 9));
        };
        auto *a = new Arm();
        arm = a;
        for (int i = 0; i < njoints; ++i) {
            const std::string name = "joint" + std::to_string(i + 1);
            const pinocchio::SE3 M = se3(placements + 12 * i);
            switch (axes[i]) {
                case 0: a->model.addJoint(parents[i], pinocchio::JointModelRX(), M, name); break;
                case 1: a->model.addJoint(parents[i], pinocchio::JointModelRY(), M, name); break;
                case 2: a->model.addJoint(parents[i], pinocchio::JointModelRZ(), M, name); break;
                default: throw std::invalid_argument("joint " + name + ": axis code must be 0, 1 or 2");
            }
        }
        if (a->model.nq != 6 || a->model.nv != 6) throw std::invalid_argument("the arm must have 6 joints");
        a->frame = a->model.addFrame(pinocchio::Frame("tool", frame_parent, se3(frame_placement),
                                                      pinocchio::OP_FRAME));
        a->data = pinocchio::Data(a->model);
        a->J = pinocchio::Data::Matrix6x::Zero(6, a->model.nv);
        a->damping = damping;
        a->eps = eps;
    });
    if (rc != 0) {
        delete arm;
        return nullptr;
    }
    return arm;
}

__attribute__((visibility("default"))) void tc_arm_free(void *arm) { delete static_cast<Arm *>(arm); }

// The frame's LOCAL Jacobian at q, row by row [6x6].
__attribute__((visibility("default"))) int tc_arm_jacobian(void *arm, const double *q, double *J) {
    return guarded([&] {
        const Mat6 jac = jacobian_local(*static_cast<Arm *>(arm), q);
        for (int i = 0; i < 36; ++i) J[i] = jac(i / 6, i % 6);
    });
}

// damped_inverse(J(q)) @ twist into qd [6].
__attribute__((visibility("default"))) int tc_arm_joint_velocities(void *arm, const double *q,
                                                                   const double *twist, double *qd) {
    return guarded([&] {
        Arm &a = *static_cast<Arm *>(arm);
        store<6>(joint_velocities(jacobian_local(a, q), Eigen::Map<const Vec6>(twist), a.damping, a.eps), qd);
    });
}

// One step of the GripperController: twist (4) = primary + N lambda, then qd = J_G^-1 twist, scaled.
__attribute__((visibility("default"))) int tc_gripper_step(void *arm, const tc_gripper_io *io) {
    return guarded([&] {
        const Vec6 primary = Eigen::Map<const Vec6>(io->terms);
        const Eigen::Map<const Eigen::Matrix<double, 6, 4, Eigen::RowMajor>> N(io->terms + 6);
        const Vec6 twist = primary + N * Eigen::Map<const Eigen::Vector4d>(io->lambda);
        Arm &a = *static_cast<Arm *>(arm);
        command(a, jacobian_local(a, io->q), twist, io->qd_limit, io->qd, io->v, io->w, io->scale);
    });
}

// One step of the CameraController (null_objective 0): the corrected law (6) or the printed one, plus the
// joint-centring twist (I - L^+ L) J_C (-k_rest (q_C - q_rest)), then qd = J_C^-1 twist, scaled.
__attribute__((visibility("default"))) int tc_camera_step(void *arm, const tc_camera_io *io) {
    return guarded([&] {
        Arm &a = *static_cast<Arm *>(arm);
        using Mat = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
        const double *t = io->terms;
        const Mat cR_G(t, 3, 3), L_v(t + 9, 2, 3), L_pinv(t + 19, 6, 4), projector(t + 43, 6, 6);
        const Eigen::Map<const Eigen::Vector4d> p(t + 15), p_d(io->p_d);
        const Eigen::Vector3d c_v_G = cR_G * Eigen::Map<const Eigen::Vector3d>(io->v_G);
        Eigen::Vector4d error = io->k_C * (p_d - p);
        Vec6 twist;
        if (io->compensate_gripper) {
            error.tail<2>() += L_v * c_v_G;
            twist = L_pinv * error;
        } else {
            twist = L_pinv * error;
            twist.head<3>() += c_v_G;
        }
        const Mat6 J = jacobian_local(a, io->q);
        if (io->use_rest) {
            const Vec6 pull = -io->k_rest * (Eigen::Map<const Vec6>(io->q) - Eigen::Map<const Vec6>(io->q_rest));
            twist += projector * (J * pull);
        }
        command(a, J, twist, io->qd_limit, io->qd, io->v, io->w, io->scale);
    });
}

}  // extern "C"
