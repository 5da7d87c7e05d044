// The closed loop of mm_pin.simulator.Simulator.run in compiled code: the plant and the sensors.
//
// What this file computes is the Python loop of Simulator.run for the package's sensor
// models, any disturbance and task reference given as samples, and any control law of
// the law protocol (mm_pin/controllers/law.py): the same formulas, in the same order, on
// Pinocchio's own C++ algorithms (crba, nonLinearEffects, integrate, forwardKinematics,
// frame Jacobians and classical accelerations) instead of its Python bindings. No physics
// and no control law is written here: the law is called through a C function pointer (a
// numba cfunc compiled from the law's Python step) or, for a plain Python law, as a Python
// callable with the GIL taken; this file only hands it the measurement, the model
// quantities it declares (task position, J, J_dot nu, M_r, h_r on its own model), the
// reference sample, its state and its parameters.
//
// The Python side (mm_pin/_native_loop.py) decides when this loop applies, samples the
// reference and the disturbance (functions of time) into arrays, allocates the logs, and
// words any divergence. The inputs come in chunks of `chunk` steps (a multiple of the
// control ratio): at the start of each later chunk the loop calls `refill(k0)`, which
// writes the inputs of steps k0 .. k0 + chunk - 1 into the same arrays, so a long run holds
// one chunk of inputs, not the whole run's. The logs keep every `log_every`-th step and
// the last one; tests/test_native_loop.py checks it against the Python loop to
// 1e-12. The round-off differs from the Python loop only where the operations differ:
// Eigen's LU and products instead of LAPACK's and NumPy's, glibc's atan2 instead of
// NumPy's.
//
// Sizes are those MobileManipulator enforces: nq = 10, nv = 7, four actuators, five tasks.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>

#include "pinocchio/multibody.hpp"
#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/joint-configuration.hpp"
#include "pinocchio/algorithm/kinematics.hpp"
#include "pinocchio/algorithm/rnea.hpp"

namespace py = pybind11;
namespace pin = pinocchio;

namespace {

constexpr int NQ = 10;
constexpr int NV = 7;
constexpr int M = 4;  // actuators
constexpr int T = 5;  // tasks (x_F, y_F, phi, x_E, y_E)

using Vec4 = Eigen::Matrix<double, M, 1>;
using Vec5 = Eigen::Matrix<double, T, 1>;
using Mat4 = Eigen::Matrix<double, M, M>;
using Mat54 = Eigen::Matrix<double, T, M>;
using MatS = Eigen::Matrix<double, NV, M>;
using MatST = Eigen::Matrix<double, M, NV>;
using VecV = Eigen::Matrix<double, NV, 1>;
using VecQ = Eigen::Matrix<double, NQ, 1>;
using Mat7 = Eigen::Matrix<double, NV, NV>;
using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using Mat6V = Eigen::Matrix<double, 6, NV>;

using RowArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

const double PI = M_PI;  // math.pi, the same double
const double TWO_PI = 2.0 * PI;

// Python's float modulo (fmod, then the sign of the divisor): what `x % y` gives in Python.
inline double py_mod(double x, double y) {
  double mod = std::fmod(x, y);
  if (mod != 0.0) {
    if ((y < 0.0) != (mod < 0.0)) mod += y;
  } else {
    mod = std::copysign(0.0, y);
  }
  return mod;
}


template <typename Derived>
bool all_finite(const Eigen::MatrixBase<Derived>& x) {
  return x.allFinite();
}

pin::SE3 se3_from(const py::array_t<double, py::array::c_style | py::array::forcecast>& H) {
  if (H.ndim() != 2 || H.shape(0) != 4 || H.shape(1) != 4) throw std::invalid_argument("a placement must be 4x4");
  auto h = H.unchecked<2>();
  Eigen::Matrix3d R;
  Eigen::Vector3d p;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = h(i, j);
    p(i) = h(i, 3);
  }
  return pin::SE3(R, p);
}

pin::JointModel joint_from(const std::string& kind, const Eigen::Vector3d& axis) {
  if (kind == "JointModelPlanar") return pin::JointModelPlanar();
  if (kind == "JointModelFreeFlyer") return pin::JointModelFreeFlyer();
  if (kind == "JointModelRX") return pin::JointModelRX();
  if (kind == "JointModelRY") return pin::JointModelRY();
  if (kind == "JointModelRZ") return pin::JointModelRZ();
  if (kind == "JointModelRUBX") return pin::JointModelRUBX();
  if (kind == "JointModelRUBY") return pin::JointModelRUBY();
  if (kind == "JointModelRUBZ") return pin::JointModelRUBZ();
  if (kind == "JointModelRevoluteUnaligned") return pin::JointModelRevoluteUnaligned(axis);
  if (kind == "JointModelRevoluteUnboundedUnaligned") return pin::JointModelRevoluteUnboundedUnaligned(axis);
  throw std::invalid_argument("joint type " + kind + " is not supported by the compiled loop");
}

// Adds the joints (kind, parent, placement, mass, lever, inertia, axis) to `model`, in order:
// the Python model's own numbers (mm_pin._native_loop.joint_tuples).
void add_joints(pin::Model& model, const std::vector<py::tuple>& joints) {
  for (std::size_t k = 0; k < joints.size(); ++k) {
    const py::tuple& j = joints[k];
    if (j.size() != 7) throw std::invalid_argument("a joint is (kind, parent, placement, mass, lever, inertia, axis)");
    auto kind = j[0].cast<std::string>();
    auto parent = j[1].cast<pin::JointIndex>();
    auto placement = se3_from(j[2].cast<RowArray>());
    auto mass = j[3].cast<double>();
    // Named: a converted array must outlive the views into it.
    const auto lever_array = j[4].cast<RowArray>();
    const auto I_array = j[5].cast<RowArray>();
    const auto axis_array = j[6].cast<RowArray>();
    if (lever_array.size() != 3 || I_array.ndim() != 2 || I_array.shape(0) != 3 || I_array.shape(1) != 3 ||
        axis_array.size() != 3)
      throw std::invalid_argument("a joint's lever and axis are (3,), its inertia (3, 3)");
    auto lever = lever_array.unchecked<1>();
    auto I = I_array.unchecked<2>();
    auto ax = axis_array.unchecked<1>();
    Eigen::Vector3d axis(ax(0), ax(1), ax(2));
    Eigen::Matrix3d inertia;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) inertia(a, b) = I(a, b);
    auto jid = model.addJoint(parent, joint_from(kind, axis), placement, "joint_" + std::to_string(k + 1));
    // Assigned, not appended: appending to a zero inertia rescales the lever by m (1/m).
    model.inertias[jid] = pin::Inertia(mass, Eigen::Vector3d(lever(0), lever(1), lever(2)), pin::Symmetric3(inertia));
  }
}

// A Pinocchio model rebuilt joint by joint from the Python model's own numbers, with the
// two frames the RAC needs (F and the tip E), the constraint basis and the layout of q.
struct KinematicModel {
  pin::Model model;
  pin::Data data;
  MatS S;
  MatST ST;
  Vec4 heading_row;
  pin::FrameIndex fid_F = 0, fid_E = 0;
  int iq_root = 0;
  std::array<int, 4> iq{};  // Pinocchio q index of wheel L, wheel R, joint 1, joint 2
  Mat7 M_fixed;             // M at the last call of mass_matrix (both triangles)
  Mat6V JF = Mat6V::Zero(), JE = Mat6V::Zero();  // frame Jacobians: the columns outside the frame's chain stay 0

  KinematicModel(const std::vector<py::tuple>& joints, const py::tuple& frame_F, const py::tuple& frame_E,
                 const RowArray& S_pin, int iq_root_, const std::vector<int>& iq_, const RowArray& heading,
                 const RowArray& armature, const RowArray& gravity) {
    add_joints(model, joints);
    if (model.nq != NQ || model.nv != NV)
      throw std::invalid_argument("the compiled loop needs nq = 10 and nv = 7, got nq = " + std::to_string(model.nq) +
                                  ", nv = " + std::to_string(model.nv));
    fid_F = model.addFrame(pin::Frame("F", frame_F[0].cast<pin::JointIndex>(), se3_from(frame_F[1].cast<RowArray>()),
                                      pin::OP_FRAME),
                           false);
    fid_E = model.addFrame(pin::Frame("E", frame_E[0].cast<pin::JointIndex>(), se3_from(frame_E[1].cast<RowArray>()),
                                      pin::OP_FRAME),
                           false);
    // Pinocchio's crba adds the armature and nonLinearEffects the gravity: the Python model's own.
    if (armature.size() != model.nv || gravity.size() != 6)
      throw std::invalid_argument("armature must be (nv,) and gravity (6,)");
    for (int i = 0; i < model.nv; ++i) model.armature(i) = armature.data()[i];
    model.gravity = pin::Motion(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(gravity.data()));
    data = pin::Data(model);
    if (S_pin.ndim() != 2 || S_pin.shape(0) != NV || S_pin.shape(1) != M) throw std::invalid_argument("S must be 7x4");
    auto s = S_pin.unchecked<2>();
    for (int i = 0; i < NV; ++i)
      for (int j = 0; j < M; ++j) S(i, j) = s(i, j);
    ST = S.transpose();
    auto hr = heading.unchecked<1>();
    for (int j = 0; j < M; ++j) heading_row(j) = hr(j);
    iq_root = iq_root_;
    if (iq_.size() != 4) throw std::invalid_argument("iq must list 4 indices");
    for (int j = 0; j < 4; ++j) iq[j] = iq_[j];
  }

  // M_r = S^T (M S) and the reduced acceleration under tau_total (the plant's forward dynamics).
  void accel(const VecQ& q, const Vec4& nu, const Vec4& tau_total, Vec4& nu_dot, Mat4& M_r) {
    VecV v = S * nu;
    accel_v(q, v, tau_total, nu_dot, M_r);
  }

  // M (nv, nv) at q, both triangles (crba fills the upper one; the Python binding mirrors it too), as a
  // fixed-size matrix so that the products with S are unrolled (no dynamic-size kernels).
  const Mat7& mass_matrix(const VecQ& q) {
    pin::crba(model, data, q, pin::Convention::LOCAL);
    M_fixed = data.M;
    M_fixed.triangularView<Eigen::StrictlyLower>() = M_fixed.transpose().triangularView<Eigen::StrictlyLower>();
    return M_fixed;
  }

  VecV nonlinear_effects(const VecQ& q, const VecV& v) {
    return Eigen::Map<const VecV>(pin::nonLinearEffects(model, data, q, v).data());
  }

  void accel_v(const VecQ& q, const VecV& v, const Vec4& tau_total, Vec4& nu_dot, Mat4& M_r) {
    M_r.noalias() = ST * (mass_matrix(q) * S);
    Vec4 rhs = tau_total - ST * nonlinear_effects(q, v);
    nu_dot = M_r.partialPivLu().solve(rhs);
  }

  // M_r (symmetrised) and h_r at (q, nu) (mm_pin.dynamics.reduced_dynamics): the law's model quantities.
  void reduced_dynamics(const VecQ& q, const Vec4& nu, Mat4& M_r, Vec4& h_r) {
    Mat4 MS = ST * mass_matrix(q) * S;
    VecV v = S * nu;
    M_r = 0.5 * (MS + MS.transpose());
    h_r = ST * nonlinear_effects(q, v);
  }

  // Physical configuration (x, y, phi, theta_L, theta_R, theta_1, theta_2) to Pinocchio's.
  VecQ q_to_pin(const std::array<double, 7>& q) const {
    VecQ out;
    out(iq_root) = q[0];
    out(iq_root + 1) = q[1];
    out(iq_root + 2) = std::cos(q[2]);
    out(iq_root + 3) = std::sin(q[2]);
    out(iq[0]) = std::cos(q[3]);
    out(iq[0] + 1) = std::sin(q[3]);
    out(iq[1]) = std::cos(q[4]);
    out(iq[1] + 1) = std::sin(q[4]);
    out(iq[2]) = q[5];
    out(iq[3]) = q[6];
    return out;
  }

  // Task position p (5,), Jacobian J (5, 4) and J_dot nu (5,) (mm_pin.dynamics.task_kinematics).
  void task_kinematics(const VecQ& q, const Vec4& nu, double phi, Vec5& p, Mat54& J, Vec5& Jdot_nu) {
    VecV v = S * nu;
    pin::forwardKinematics(model, data, q, v, VecV::Zero());
    pin::computeJointJacobians(model, data);
    pin::getFrameJacobian(model, data, fid_F, pin::LOCAL_WORLD_ALIGNED, JF);
    pin::getFrameJacobian(model, data, fid_E, pin::LOCAL_WORLD_ALIGNED, JE);
    J.topRows<2>().noalias() = JF.topRows<2>() * S;
    J.row(2) = heading_row.transpose();
    J.bottomRows<2>().noalias() = JE.topRows<2>() * S;
    // Copies: linear() of the returned temporary would dangle.
    const Eigen::Vector3d aF = pin::getFrameClassicalAcceleration(model, data, fid_F, pin::LOCAL_WORLD_ALIGNED).linear();
    const Eigen::Vector3d aE = pin::getFrameClassicalAcceleration(model, data, fid_E, pin::LOCAL_WORLD_ALIGNED).linear();
    const Eigen::Vector3d F = pin::updateFramePlacement(model, data, fid_F).translation();
    const Eigen::Vector3d E = pin::updateFramePlacement(model, data, fid_E).translation();
    p << F(0), F(1), phi, E(0), E(1);
    Jdot_nu << aF(0), aF(1), 0.0, aE(0), aE(1);
  }
};

// The commutator-free RK4 step of mm_pin._fastpath.PlantKernel on a KinematicModel (the plant).
void rk4_step(KinematicModel& km, double h, const VecQ& q, const Vec4& nu, const Vec4& a1, const Vec4& tau_mid,
              const Vec4& tau_end, VecQ& q_new, Vec4& nu_new) {
  const pin::Model& model = km.model;
  const double hh = 0.5 * h;
  const double c = h * h / 12.0;
  Mat4 M_r;
  VecV inc1 = (hh * km.S) * nu;  // h/2 S nu_1
  VecQ q2, q3, q4, qa;
  pin::integrate(model, q, inc1, q2);
  Vec4 nu2 = nu + hh * a1;
  VecV v2 = km.S * nu2;
  Vec4 a2, a3, a4;
  km.accel_v(q2, v2, tau_mid, a2, M_r);

  pin::integrate(model, q, (hh * v2).eval(), q3);
  Vec4 nu3 = nu + hh * a2;
  VecV v3 = km.S * nu3;
  km.accel_v(q3, v3, tau_mid, a3, M_r);

  pin::integrate(model, q2, (h * v3 - inc1).eval(), q4);  // h S (nu_3 - nu_1 / 2)
  Vec4 nu4 = nu + h * a3;                                  // = nu_2 + h (a_3 - a_1 / 2)
  VecV v4 = km.S * nu4;
  km.accel_v(q4, v4, tau_end, a4, M_r);

  // The two configuration increments and the velocity update of the Python kernel's K.
  VecV w1 = inc1 + km.S * (c * (a1 + a2 - a3));
  VecV w2 = inc1 + km.S * (c * (a1 + a2 + 3.0 * a3));
  Vec4 w3 = (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
  pin::integrate(model, q, w1, qa);
  pin::integrate(model, qa, w2, q_new);
  nu_new = nu + w3;
}

// The slip plant of mm_pin/slip.py (SlipPlant.step): the platform a free planar body, the
// wheel-ground forces a regularised Coulomb law on the dynamic normal loads of
// mm_pin/loads.py (SupportLoads.normal_forces_full), one semi-implicit Euler step linearly
// implicit in the friction. The same formulas in the same order; the plant's Pinocchio
// model is the loop's KinematicModel, the loads' free-flyer model is built here.
struct SlipPlantModel {
  pin::Model ff;
  pin::Data ff_data;
  Eigen::Matrix<double, 3, NV> A;  // slip velocities (lateral, long L, long R) from v, Pinocchio's order
  Eigen::Matrix<double, NV, 3> AT;
  MatS B;                              // actuators -> generalised forces, Pinocchio's order
  std::array<int, NV> perm{};          // physical index -> Pinocchio index
  Eigen::MatrixXd distribute;          // (n_contacts, 3): N from (sum N, sum x N, sum y N)
  std::array<int, 4> ff_iq{}, ff_iv{};  // free-flyer q and v index of wheel L, wheel R, joint 1, joint 2
  double r = 0.0, mu = 0.0, k = 0.0;
  Eigen::VectorXd qf, vf, af;  // the loads' free-flyer state, reused from step to step

  SlipPlantModel(const std::vector<py::tuple>& ff_joints, const RowArray& ff_armature, const RowArray& ff_gravity,
                 const RowArray& A_pin, const RowArray& B_pin, const std::vector<int>& perm_,
                 const RowArray& distribute_, const std::vector<int>& ff_iq_, const std::vector<int>& ff_iv_,
                 double r_, double mu_, double k_) {
    add_joints(ff, ff_joints);
    if (ff.nq != NQ + 3 || ff.nv != NV + 3 || ff_armature.size() != ff.nv || ff_gravity.size() != 6)
      throw std::invalid_argument("the loads' model must be the robot on a free-flyer (nq 13, nv 10)");
    for (int i = 0; i < ff.nv; ++i) ff.armature(i) = ff_armature.data()[i];
    ff.gravity = pin::Motion(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(ff_gravity.data()));
    ff_data = pin::Data(ff);
    qf = Eigen::VectorXd::Zero(ff.nq);
    vf = Eigen::VectorXd::Zero(ff.nv);
    af = Eigen::VectorXd::Zero(ff.nv);
    if (A_pin.ndim() != 2 || A_pin.shape(0) != 3 || A_pin.shape(1) != NV || B_pin.ndim() != 2 ||
        B_pin.shape(0) != NV || B_pin.shape(1) != M || perm_.size() != NV || ff_iq_.size() != 4 ||
        ff_iv_.size() != 4 || distribute_.ndim() != 2 || distribute_.shape(1) != 3)
      throw std::invalid_argument("A (3, 7), B (7, 4), perm (7), distribute (n, 3), ff indices (4)");
    A = Eigen::Map<const Eigen::Matrix<double, 3, NV, Eigen::RowMajor>>(A_pin.data());
    AT = A.transpose();
    B = Eigen::Map<const Eigen::Matrix<double, NV, M, Eigen::RowMajor>>(B_pin.data());
    for (int i = 0; i < NV; ++i) perm[i] = perm_[i];
    for (int i = 0; i < 4; ++i) {
      ff_iq[i] = ff_iq_[i];
      ff_iv[i] = ff_iv_[i];
    }
    distribute = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(
        distribute_.data(), distribute_.shape(0), 3);
    r = r_;
    mu = mu_;
    k = k_;
  }

  int contacts() const { return static_cast<int>(distribute.rows()); }

  // SupportLoads.normal_forces_full at the plant state (Pinocchio's order) and acceleration a.
  void normal_loads(const KinematicModel& km, const VecQ& q, const VecV& v, const VecV& a, Eigen::VectorXd& N) {
    const int i = km.iq_root;
    const double phi = std::atan2(q(i + 3), q(i + 2));
    const double thL = std::atan2(q(km.iq[0] + 1), q(km.iq[0]));
    const double thR = std::atan2(q(km.iq[1] + 1), q(km.iq[1]));
    // Every entry the rnea reads is set below but the free-flyer's roll, pitch, height and their rates, which stay 0.
    qf(0) = q(i);
    qf(1) = q(i + 1);
    qf(5) = std::sin(0.5 * phi);
    qf(6) = std::cos(0.5 * phi);
    qf(ff_iq[0]) = std::cos(thL);
    qf(ff_iq[0] + 1) = std::sin(thL);
    qf(ff_iq[1]) = std::cos(thR);
    qf(ff_iq[1] + 1) = std::sin(thR);
    qf(ff_iq[2]) = q(km.iq[2]);
    qf(ff_iq[3]) = q(km.iq[3]);
    vf(0) = v(perm[0]);
    vf(1) = v(perm[1]);
    vf(5) = v(perm[2]);
    af(0) = a(perm[0]);
    af(1) = a(perm[1]);
    af(5) = a(perm[2]);
    for (int j = 0; j < 4; ++j) {
      vf(ff_iv[j]) = v(perm[3 + j]);
      af(ff_iv[j]) = a(perm[3 + j]);
    }
    const Eigen::VectorXd W = pin::rnea(ff, ff_data, qf, vf, af).head<6>();
    const Eigen::Vector3d resultant(W(2), -W(4) - r * W(0), W(3) - r * W(1));
    N = distribute * resultant;
  }

  // SlipModel.wheel_force: the force (2,) at slip s (2,) and load N, and its Jacobian (2, 2).
  void wheel_force(const Eigen::Vector2d& s, double N, Eigen::Vector2d& F, Eigen::Matrix2d& J) const {
    if (N <= 0.0) {
      F.setZero();
      J.setZero();
      return;
    }
    const double c = mu * N;
    const double eps = c / k;
    const double rho = std::sqrt(s.dot(s) + eps * eps);
    F = -c * s / rho;
    J = -c * (Eigen::Matrix2d::Identity() / rho - (s * s.transpose()) / std::pow(rho, 3.0));
  }

  // One step from (q, v) under tau_total with the last step's acceleration a_prev: (q_next, v_next),
  // the acceleration a, the slip s (3,) and the normal loads N at the step's start.
  void step(KinematicModel& km, const VecQ& q, const VecV& v, const Vec4& tau_total, const VecV& a_prev, double dt,
            VecQ& q_next, VecV& v_next, VecV& a, Eigen::Vector3d& s, Eigen::VectorXd& N) {
    const Mat7& Mq = km.mass_matrix(q);
    const VecV h = km.nonlinear_effects(q, v);
    normal_loads(km, q, v, a_prev, N);
    s = A * v;
    Eigen::Vector2d FL, FR;
    Eigen::Matrix2d JL, JR;
    wheel_force(Eigen::Vector2d(s(1), s(0)), N(0), FL, JL);  // wheel L: (long, lat) = (s1, s0)
    wheel_force(Eigen::Vector2d(s(2), s(0)), N(1), FR, JR);  // wheel R: (s2, s0)
    const Eigen::Vector3d lam(FL(1) + FR(1), FL(0), FR(0));
    Eigen::Matrix3d D = Eigen::Matrix3d::Zero();
    D(0, 0) = JL(1, 1) + JR(1, 1);
    D(0, 1) = JL(1, 0);
    D(0, 2) = JR(1, 0);
    D(1, 0) = JL(0, 1);
    D(1, 1) = JL(0, 0);
    D(2, 0) = JR(0, 1);
    D(2, 2) = JR(0, 0);
    const Mat7 lhs = Mq - dt * (AT * D * A);
    const VecV rhs = dt * (B * tau_total - h + AT * lam);
    const VecV dv = lhs.partialPivLu().solve(rhs);
    v_next = v + dv;
    pin::integrate(km.model, q, (v_next * dt).eval(), q_next);
    a = dv / dt;
  }
};

// The physical configuration after a step, continued by unwrapping (mm_pin._fastpath.PhysicalState).
void unwrap_physical(const KinematicModel& km, const VecQ& q_pin, std::array<double, 7>& phys) {
  const int ip = km.iq_root;
  const double w0 = std::atan2(q_pin(ip + 3), q_pin(ip + 2));
  const double wL = std::atan2(q_pin(km.iq[0] + 1), q_pin(km.iq[0]));
  const double wR = std::atan2(q_pin(km.iq[1] + 1), q_pin(km.iq[1]));
  const double p2 = phys[2], p3 = phys[3], p4 = phys[4];
  phys[0] = q_pin(ip);
  phys[1] = q_pin(ip + 1);
  phys[2] = p2 + py_mod(w0 - p2 + PI, TWO_PI) - PI;
  phys[3] = p3 + py_mod(wL - p3 + PI, TWO_PI) - PI;
  phys[4] = p4 + py_mod(wR - p4 + PI, TWO_PI) - PI;
  phys[5] = q_pin(km.iq[2]);
  phys[6] = q_pin(km.iq[3]);
}

enum Status : int { COMPLETED = 0, BOUND = 1, TAU_NOT_FINITE = 2, STATE_NOT_FINITE = 3, LAW_BAD_OUTPUT = 4 };
enum SensorKind : int { IDEAL = 0, ACTUATOR = 1 };
enum AccelKind : int { ACC_TRUE = 0, ACC_ACCELEROMETER = 1, ACC_ENCODER = 2 };

// ActuatorSensors (mm_pin.sensors) over one run: current x Ktn x gear with noise, range and
// quantisation; true, noisy or encoder-differenced acceleration; first-order filter; delay.
struct ActuatorSensorModel {
  double k = 1.0, alpha = 1.0, Ts = 1.0;
  double current_noise = 0.0, current_lsb = 0.0, current_range = -1.0;  // range < 0: none
  int accel_kind = ACC_TRUE;
  double accel_noise = 0.0, encoder_step = 1.0;
  int extra_delay = 0;
  const double* z = nullptr;  // standard normal draws, z_per_sample per sample, current first
  int z_per_sample = 0;

  bool have_filtered = false;
  Vec4 f_tau, f_acc;
  std::deque<std::array<Vec4, 2>> queue;
  std::deque<Vec4> angles;

  void measure(std::int64_t sample, const std::array<double, 7>& q, const Vec4& tau_true, const Vec4& accel_true,
               Vec4& tau_out, Vec4& accel_out) {
    const double* zs = z == nullptr ? nullptr : z + sample * z_per_sample;  // sample: index within the chunk
    int used = 0;
    Vec4 current = tau_true / k;
    if (current_noise > 0.0) {
      for (int i = 0; i < M; ++i) current(i) = current(i) + (0.0 + current_noise * zs[used + i]);
      used += M;
    }
    if (current_range >= 0.0) current = current.cwiseMax(-current_range).cwiseMin(current_range);
    if (current_lsb > 0.0) {
      for (int i = 0; i < M; ++i) current(i) = std::nearbyint(current(i) / current_lsb) * current_lsb;
    }
    Vec4 tau = k * current;
    Vec4 accel;
    if (accel_kind == ACC_ENCODER) {
      Vec4 quantised;
      for (int i = 0; i < M; ++i) quantised(i) = std::nearbyint(q[3 + i] / encoder_step) * encoder_step;
      angles.push_back(quantised);
      if (angles.size() > 3) angles.pop_front();
      if (angles.size() == 3) {
        accel = (angles[2] - 2.0 * angles[1] + angles[0]) / std::pow(Ts, 2.0);
      } else {
        accel.setZero();
      }
    } else {
      accel = accel_true;
      if (accel_kind == ACC_ACCELEROMETER && accel_noise > 0.0) {
        for (int i = 0; i < M; ++i) accel(i) = accel(i) + (0.0 + accel_noise * zs[used + i]);
      }
    }
    if (!have_filtered) {
      f_tau = tau;
      f_acc = accel;
      have_filtered = true;
    } else {
      f_tau = f_tau + alpha * (tau - f_tau);
      f_acc = f_acc + alpha * (accel - f_acc);
    }
    queue.push_back({f_tau, f_acc});
    while (static_cast<int>(queue.size()) > extra_delay + 1) queue.pop_front();
    tau_out = queue.front()[0];
    accel_out = queue.front()[1];
  }
};

// A log the loop writes into: it must be the caller's own float64, C-ordered, writeable
// array (a converted copy would swallow the writes).
double* data_of(py::array& a, std::int64_t rows, std::int64_t cols, const char* name) {
  const bool ok = a.dtype().is(py::dtype::of<double>()) && (a.flags() & py::array::c_style) && a.writeable() &&
                  a.ndim() == (cols > 0 ? 2 : 1) && a.shape(0) >= rows && (cols == 0 || a.shape(1) == cols);
  if (!ok) throw std::invalid_argument(std::string(name) + " must be a writeable C-ordered float64 array of " +
                                       std::to_string(rows) + " x " + std::to_string(cols));
  return static_cast<double*>(a.mutable_data());
}

using OutArray = py::array_t<double, py::array::c_style>;
using LogArray = py::array;

// The law protocol's C ABI (mm_pin/controllers/_compile.py): returns 0, or 1 when the
// step's outputs do not have the declared sizes.
using LawFn = std::int32_t (*)(double t, const double* y, const double* mq, const double* ref, const double* x,
                               std::int64_t n_x, const double* p, std::int64_t n_p, double* tau, double* x_next,
                               double* sig, std::int64_t n_sig);

constexpr int Y_SIZE = 19, MQ_SIZE = 50, REF_SIZE = 15;

// A law: a function pointer, or a Python callable step(t, y, mq, ref, x, p) -> (tau, x_next, sig)
// that gets the same buffers as NumPy arrays (created once, refilled before each call).
struct LawCall {
  LawFn fn = nullptr;
  py::object step;
  py::object y_arr, mq_arr, ref_arr, x_arr, p_arr;
  std::int64_t n_x = 0, n_p = 0, n_sig = 0;

  // Fills tau, x_next and sig; returns the status (COMPLETED or LAW_BAD_OUTPUT). Without the GIL.
  int call(double t, const double* y, const double* mq, const double* ref, const double* x, const double* p,
           double* tau, double* x_next, double* sig) {
    if (fn != nullptr) return fn(t, y, mq, ref, x, n_x, p, n_p, tau, x_next, sig, n_sig) == 0 ? COMPLETED : LAW_BAD_OUTPUT;
    py::gil_scoped_acquire acquire;
    const py::object result = step(t, y_arr, mq_arr, ref_arr, x_arr, p_arr);
    if (!py::isinstance<py::tuple>(result)) return LAW_BAD_OUTPUT;  // as the Python loop: (tau, x_next, sig)
    const py::tuple out = result.cast<py::tuple>();
    if (out.size() != 3) return LAW_BAD_OUTPUT;
    const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(out[0]);
    const auto b = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(out[1]);
    const auto c = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(out[2]);
    if (!a || !b || !c || a.ndim() != 1 || b.ndim() != 1 || c.ndim() != 1 || a.size() != M || b.size() != n_x ||
        c.size() != n_sig)
      return LAW_BAD_OUTPUT;
    std::copy(a.data(), a.data() + M, tau);
    std::copy(b.data(), b.data() + n_x, x_next);
    std::copy(c.data(), c.data() + n_sig, sig);
    return COMPLETED;
  }
};

double* buffer_of(const py::array& a, std::int64_t size, const char* name) {
  const bool ok = a.dtype().is(py::dtype::of<double>()) && (a.flags() & py::array::c_style) && a.ndim() == 1 &&
                  a.shape(0) == size;
  if (!ok) throw std::invalid_argument(std::string(name) + " must be a C-ordered float64 array of " + std::to_string(size));
  return static_cast<double*>(const_cast<void*>(a.data()));
}

// Simulator.run's loop. Returns (status, k) where k is the step at which the run stopped
// (see Status). `callback` (None or callback(t, q, nu)) is called every `callback_every`
// steps where the Python loop calls it; pending signals (Ctrl-C) are checked every 4096
// steps. Either, or a Python law, may raise: the exception leaves the loop and reaches the
// caller. `y_buf`, `mq_buf`, `ref_buf`, `x_buf` (the law's state, initial on entry, final
// on return) and `p_buf` are the law's input buffers; `ctrl` computes its model quantities.
py::tuple run_loop(KinematicModel& plant, KinematicModel& ctrl, const py::dict& cfg, const py::object& callback,
                   std::uintptr_t law_address, const py::object& law_step, const py::array& y_buf,
                   const py::array& mq_buf, const py::array& ref_buf, const py::array& x_buf, const py::array& p_buf,
                   LogArray t_log, const RowArray& q_pin0, const RowArray& q0, const RowArray& nu0, LogArray ref,
                   LogArray d_mid, LogArray d_end, LogArray d_log, LogArray noise, const py::object& refill,
                   LogArray q_log, LogArray nu_log, LogArray nu_dot_log, LogArray tau_log, LogArray tau_d_log,
                   LogArray sig_log, LogArray x_log, LogArray tau_out, LogArray last_state, LogArray last_sig,
                   const py::object& slip_plant, LogArray vp_log, LogArray slip_log, LogArray load_log) {
  auto n = cfg["n"].cast<std::int64_t>();  // the last step is n - 1; refill may end the run earlier
  const auto n_total = cfg["n_total"].cast<std::int64_t>();
  const auto chunk = cfg["chunk"].cast<std::int64_t>();
  const auto log_every = cfg["log_every"].cast<std::int64_t>();
  const auto n_log = cfg["n_log"].cast<std::int64_t>();
  const auto ratio = cfg["ratio"].cast<std::int64_t>();
  const auto h = cfg["dt"].cast<double>();
  const auto nu_max = cfg["nu_max"].cast<double>();
  const auto check_limits = cfg["check_limits"].cast<bool>();
  const auto limits = cfg["limits"].cast<std::array<double, 4>>();
  // The drives (mm_pin/actuators.py, the same formula): effort, and a torque-speed line to the no-load speed.
  const auto clip_torque = cfg["clip_torque"].cast<bool>();
  const auto effort = cfg["effort"].cast<std::array<double, 4>>();
  const auto speed = cfg["speed"].cast<std::array<double, 4>>();
  const auto needs_kinematics = cfg["needs_kinematics"].cast<bool>();
  const auto needs_dynamics = cfg["needs_dynamics"].cast<bool>();
  const auto sensor_kind = cfg["sensors"].cast<int>();
  const auto callback_every = cfg["callback_every"].cast<std::int64_t>();
  const bool has_callback = !callback.is_none();
  if (callback_every < 1) throw std::invalid_argument("callback_every must be >= 1");
  if (chunk < 1 || chunk % ratio != 0 || log_every < 1) throw std::invalid_argument("bad chunk or log_every");
  if (n_total < n || (chunk < n_total && refill.is_none())) throw std::invalid_argument("inputs need a refill");
  const std::int64_t chunk_samples = chunk / ratio;

  LawCall law;
  law.n_x = x_buf.ndim() == 1 ? x_buf.shape(0) : -1;
  law.n_p = p_buf.ndim() == 1 ? p_buf.shape(0) : -1;
  law.n_sig = sig_log.ndim() == 2 ? sig_log.shape(1) : -1;
  if (law.n_x < 0 || law.n_p < 0 || law.n_sig < 0) throw std::invalid_argument("bad law buffers");
  double* Y = buffer_of(y_buf, Y_SIZE, "y_buf");
  double* MQ = buffer_of(mq_buf, MQ_SIZE, "mq_buf");
  double* REFB = buffer_of(ref_buf, REF_SIZE, "ref_buf");
  double* X = buffer_of(x_buf, law.n_x, "x_buf");
  const double* P = buffer_of(p_buf, law.n_p, "p_buf");
  if (law_address != 0) {
    law.fn = reinterpret_cast<LawFn>(law_address);
  } else {
    if (law_step.is_none()) throw std::invalid_argument("a law address or a Python step is needed");
    law.step = law_step;
    law.y_arr = y_buf;
    law.mq_arr = mq_buf;
    law.ref_arr = ref_buf;
    law.x_arr = x_buf;
    law.p_arr = p_buf;
  }

  ActuatorSensorModel sensors;
  if (sensor_kind == ACTUATOR) {
    sensors.k = cfg["k"].cast<double>();
    sensors.alpha = cfg["alpha"].cast<double>();
    sensors.Ts = cfg["Ts_sensors"].cast<double>();
    sensors.current_noise = cfg["current_noise"].cast<double>();
    sensors.current_lsb = cfg["current_lsb"].cast<double>();
    sensors.current_range = cfg["current_range"].cast<double>();
    sensors.accel_kind = cfg["accel_kind"].cast<int>();
    sensors.accel_noise = cfg["accel_noise"].cast<double>();
    sensors.encoder_step = cfg["encoder_step"].cast<double>();
    sensors.extra_delay = cfg["extra_delay"].cast<int>();
    sensors.z_per_sample = cfg["z_per_sample"].cast<int>();
    if (sensors.z_per_sample > 0) sensors.z = data_of(noise, chunk_samples, sensors.z_per_sample, "noise");
  } else if (sensor_kind != IDEAL) {
    throw std::invalid_argument("unknown sensor kind");
  }

  // Inputs of one chunk, indexed from its first step k0 (refill rewrites them in place).
  const double* R = data_of(ref, chunk_samples, REF_SIZE, "ref");
  const double* Dm = data_of(d_mid, chunk, 4, "d_mid");
  const double* De = data_of(d_end, chunk, 4, "d_end");
  const double* Dl = data_of(d_log, chunk + 1, 4, "d_log");
  // Logs: row k / log_every for every log_every-th step, and row n_log - 1 for the last step.
  double* TL = data_of(t_log, n_log, 0, "t_log");
  double* Q = data_of(q_log, n_log, 7, "q_log");
  double* NU = data_of(nu_log, n_log, 4, "nu_log");
  double* NUD = data_of(nu_dot_log, n_log, 4, "nu_dot_log");
  double* TAU = data_of(tau_log, n_log, 4, "tau_log");
  double* TAUD = data_of(tau_d_log, n_log, 4, "tau_d_log");
  double* SIG = law.n_sig > 0 ? data_of(sig_log, n_log, law.n_sig, "sig_log") : nullptr;
  double* XLOG = law.n_x > 0 ? data_of(x_log, n_log, law.n_x, "x_log") : nullptr;
  double* TAU_OUT = data_of(tau_out, 4, 0, "tau_out");
  double* LAST_STATE = data_of(last_state, 11, 0, "last_state");  // (q, nu) of the step reached
  double* LAST_SIG = law.n_sig > 0 ? data_of(last_sig, law.n_sig, 0, "last_sig") : nullptr;  // signals held last
  if (q_pin0.size() != NQ || q0.size() != 7 || nu0.size() != M) throw std::invalid_argument("bad initial state");
  // The slip plant (None: the rolling plant) and its own logs: platform velocity, slip, normal loads.
  SlipPlantModel* slip = slip_plant.is_none() ? nullptr : slip_plant.cast<SlipPlantModel*>();
  const int n_contacts = slip == nullptr ? 0 : slip->contacts();
  double* VP = slip == nullptr ? nullptr : data_of(vp_log, n_log, 3, "vp_log");
  double* SL = slip == nullptr ? nullptr : data_of(slip_log, n_log, 3, "slip_log");
  double* NL = slip == nullptr ? nullptr : data_of(load_log, n_log, n_contacts, "load_log");

  VecQ q_pin;
  for (int i = 0; i < NQ; ++i) q_pin(i) = q_pin0.data()[i];
  std::array<double, 7> phys;
  for (int i = 0; i < 7; ++i) phys[i] = q0.data()[i];
  Vec4 nu;
  for (int i = 0; i < M; ++i) nu(i) = nu0.data()[i];
  std::fill(LAST_STATE, LAST_STATE + 11, 0.0);
  std::fill(MQ, MQ + MQ_SIZE, std::numeric_limits<double>::quiet_NaN());

  int status = COMPLETED;
  std::int64_t stop = n - 1;
  Vec4 out_tau = Vec4::Zero();
  {
    py::gil_scoped_release release;
    Vec4 tau = Vec4::Zero();
    Vec4 tau_d = Eigen::Map<const Vec4>(Dl);
    Vec4 nu_dot_before, a1, a_meas, tau_meas, new_tau;
    Mat4 M_r_before;
    // The slip plant's state is (q, v) with the last step's acceleration; it starts rolling, at rest acceleration.
    VecV v_slip = plant.S * nu, a_slip = VecV::Zero(), v_next, a_next;
    Eigen::Vector3d slip_now = Eigen::Vector3d::Zero();
    Eigen::VectorXd loads_now = Eigen::VectorXd::Zero(n_contacts);
    if (slip == nullptr) {
      plant.accel(q_pin, nu, tau + tau_d, nu_dot_before, M_r_before);
    } else {
      nu_dot_before.setZero();
    }
    std::vector<double> x_next(static_cast<std::size_t>(law.n_x), 0.0), signals(static_cast<std::size_t>(law.n_sig), 0.0);
    Vec5 p, Jdot_nu;
    Mat54 J;
    Mat4 Mc;
    Vec4 hc;
    VecQ q_next;
    Vec4 nu_next;
    std::int64_t k0 = 0;  // first step of the current input chunk
    for (std::int64_t k = 0; k < n; ++k) {
      if (k > 0 && k % chunk == 0) {
        py::gil_scoped_acquire acquire;
        n = std::min(n, refill(k).cast<std::int64_t>());
        k0 = k;
      }
      const double t_k = static_cast<double>(k) * h;  // = numpy.arange(n) * dt, the Python loop's times
      const std::int64_t row = k % log_every == 0 ? k / log_every : (k == n_total - 1 ? n_log - 1 : -1);
      for (int i = 0; i < 7; ++i) LAST_STATE[i] = phys[i];
      for (int i = 0; i < M; ++i) LAST_STATE[7 + i] = nu(i);
      if (row >= 0) {
        TL[row] = t_k;
        for (int i = 0; i < 7; ++i) Q[row * 7 + i] = phys[i];
        for (int i = 0; i < M; ++i) NU[row * 4 + i] = nu(i);
      }
      bool out = (nu.array().abs() > nu_max).any();
      if (check_limits && !(limits[0] <= phys[5] && phys[5] <= limits[1] && limits[2] <= phys[6] && phys[6] <= limits[3]))
        out = true;
      if (out) {
        status = BOUND;
        stop = k;
        break;
      }
      if (has_callback && k % callback_every == 0) {
        py::gil_scoped_acquire acquire;
        OutArray q_copy(7), nu_copy(4);
        std::copy(LAST_STATE, LAST_STATE + 7, q_copy.mutable_data());
        std::copy(LAST_STATE + 7, LAST_STATE + 11, nu_copy.mutable_data());
        callback(t_k, q_copy, nu_copy);
      }
      if ((k & 4095) == 4095) {
        py::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      }
      if (k % ratio == 0) {
        const std::int64_t s = (k - k0) / ratio;  // the sample's row in this chunk's inputs
        // What the law reads: the measurement, its model quantities and the reference sample.
        if (sensor_kind == ACTUATOR) {
          sensors.measure(s, phys, tau, nu_dot_before, tau_meas, a_meas);
        } else {
          tau_meas = tau;
          a_meas = nu_dot_before;
        }
        for (int i = 0; i < 7; ++i) Y[i] = phys[i];
        for (int i = 0; i < M; ++i) {
          Y[7 + i] = nu(i);
          Y[11 + i] = a_meas(i);
          Y[15 + i] = tau_meas(i);
        }
        if (needs_kinematics || needs_dynamics) {
          const VecQ qc = ctrl.q_to_pin(phys);
          if (needs_kinematics) {
            ctrl.task_kinematics(qc, nu, phys[2], p, J, Jdot_nu);
            for (int i = 0; i < T; ++i) {
              MQ[i] = p(i);
              MQ[25 + i] = Jdot_nu(i);
              for (int j = 0; j < M; ++j) MQ[5 + i * M + j] = J(i, j);
            }
          }
          if (needs_dynamics) {
            ctrl.reduced_dynamics(qc, nu, Mc, hc);
            for (int i = 0; i < M; ++i) {
              MQ[46 + i] = hc(i);
              for (int j = 0; j < M; ++j) MQ[30 + i * M + j] = Mc(i, j);
            }
          }
        }
        std::copy(R + s * REF_SIZE, R + (s + 1) * REF_SIZE, REFB);
        // The law (its outputs start as NaN: a compiled step that raised leaves them so).
        new_tau.setConstant(std::numeric_limits<double>::quiet_NaN());
        const int law_status = law.call(t_k, Y, MQ, REFB, X, P, new_tau.data(), x_next.data(), signals.data());
        if (law_status != COMPLETED) {
          status = law_status;
          stop = k;
          break;
        }
        if (!all_finite(new_tau)) {
          status = TAU_NOT_FINITE;
          stop = k;
          out_tau = new_tau;
          break;
        }
        if (clip_torque) {
          for (int i = 0; i < M; ++i) {
            const double w = nu(i) / speed[i];
            const double hi = effort[i] * std::min(1.0, std::max(-1.0, 1.0 - w));
            const double lo = -effort[i] * std::min(1.0, std::max(-1.0, 1.0 + w));
            new_tau(i) = std::min(std::max(new_tau(i), lo), hi);
          }
        }
        std::copy(x_next.begin(), x_next.end(), X);
        if (slip == nullptr) a1 = nu_dot_before + M_r_before.partialPivLu().solve(new_tau - tau);
        tau = new_tau;
      } else {
        a1 = nu_dot_before;
      }
      if (slip != nullptr) {  // the step is taken here (the last one too): its acceleration is logged
        slip->step(plant, q_pin, v_slip, tau + tau_d, a_slip, h, q_next, v_next, a_next, slip_now, loads_now);
        for (int i = 0; i < M; ++i) a1(i) = a_next(slip->perm[3 + i]);
      }
      if (row >= 0) {
        for (int i = 0; i < M; ++i) {
          TAU[row * 4 + i] = tau(i);
          TAUD[row * 4 + i] = tau_d(i);
          NUD[row * 4 + i] = a1(i);
        }
        for (std::int64_t i = 0; i < law.n_sig; ++i) SIG[row * law.n_sig + i] = signals[i];
        for (std::int64_t i = 0; i < law.n_x; ++i) XLOG[row * law.n_x + i] = X[i];
        if (slip != nullptr) {
          for (int i = 0; i < 3; ++i) {
            VP[row * 3 + i] = v_slip(slip->perm[i]);
            SL[row * 3 + i] = slip_now(i);
          }
          for (int i = 0; i < n_contacts; ++i) NL[row * n_contacts + i] = loads_now(i);
        }
      }
      for (std::int64_t i = 0; i < law.n_sig; ++i) LAST_SIG[i] = signals[i];
      if (k == n - 1) break;
      if (slip != nullptr) {
        tau_d = Eigen::Map<const Vec4>(Dl + (k + 1 - k0) * 4);
        if (!all_finite(v_next) || !all_finite(q_next)) {
          status = STATE_NOT_FINITE;
          stop = k;
          break;
        }
        q_pin = q_next;
        v_slip = v_next;
        a_slip = a_next;
        for (int i = 0; i < M; ++i) {
          nu(i) = v_slip(slip->perm[3 + i]);
          nu_dot_before(i) = a_slip(slip->perm[3 + i]);
        }
        unwrap_physical(plant, q_pin, phys);
        continue;
      }
      const Vec4 tau_mid = tau + Eigen::Map<const Vec4>(Dm + (k - k0) * 4);
      const Vec4 tau_end = tau + Eigen::Map<const Vec4>(De + (k - k0) * 4);
      rk4_step(plant, h, q_pin, nu, a1, tau_mid, tau_end, q_next, nu_next);
      tau_d = Eigen::Map<const Vec4>(Dl + (k + 1 - k0) * 4);
      if (!all_finite(nu_next) || !all_finite(q_next)) {
        status = STATE_NOT_FINITE;
        stop = k;
        break;
      }
      q_pin = q_next;
      nu = nu_next;
      unwrap_physical(plant, q_pin, phys);
      plant.accel(q_pin, nu, tau + tau_d, nu_dot_before, M_r_before);
    }
  }
  for (int i = 0; i < M; ++i) TAU_OUT[i] = out_tau(i);
  return py::make_tuple(status, stop);
}

// M (7, 7, symmetric), nle (7,) of a KinematicModel at (q, v): for the tests against Python's Pinocchio.
py::tuple crba_nle(KinematicModel& km, const RowArray& q, const RowArray& v) {
  if (q.size() != NQ || v.size() != NV) throw std::invalid_argument("q must be (10,) and v (7,)");
  VecQ qq;
  VecV vv;
  for (int i = 0; i < NQ; ++i) qq(i) = q.data()[i];
  for (int i = 0; i < NV; ++i) vv(i) = v.data()[i];
  const Mat7& Mq = km.mass_matrix(qq);
  OutArray Mo({NV, NV});
  for (int i = 0; i < NV; ++i)
    for (int j = 0; j < NV; ++j) Mo.mutable_at(i, j) = Mq(i, j);
  const auto& h = pin::nonLinearEffects(km.model, km.data, qq, vv);
  OutArray ho(NV);
  for (int i = 0; i < NV; ++i) ho.mutable_at(i) = h(i);
  return py::make_tuple(Mo, ho);
}

// Task position (5,), J (5, 4) and J_dot nu (5,) at physical q (7,) and nu (4,): for the tests.
py::tuple task_kinematics(KinematicModel& km, const RowArray& q, const RowArray& nu) {
  if (q.size() != 7 || nu.size() != M) throw std::invalid_argument("q must be (7,) and nu (4,)");
  std::array<double, 7> phys;
  for (int i = 0; i < 7; ++i) phys[i] = q.data()[i];
  Vec4 n4 = Eigen::Map<const Vec4>(nu.data());
  Vec5 p, Jdot_nu;
  Mat54 J;
  km.task_kinematics(km.q_to_pin(phys), n4, phys[2], p, J, Jdot_nu);
  OutArray po(T), Jo({T, M}), ao(T);
  for (int i = 0; i < T; ++i) {
    po.mutable_at(i) = p(i);
    ao.mutable_at(i) = Jdot_nu(i);
    for (int j = 0; j < M; ++j) Jo.mutable_at(i, j) = J(i, j);
  }
  return py::make_tuple(po, Jo, ao);
}

// The floor of bench/bench_closed_loop.py called from C++: mean wall time in [s] of `calls`
// repetitions of 4 x (crba + nonLinearEffects) + the task kinematics' Pinocchio calls at
// (q, v). Pinocchio's own work per closed-loop step, without any call overhead.
double floor_step_seconds(KinematicModel& km, const RowArray& q, const RowArray& v, int calls) {
  if (q.size() != NQ || v.size() != NV || calls < 1) throw std::invalid_argument("q (10,), v (7,), calls >= 1");
  const VecQ qq = Eigen::Map<const VecQ>(q.data());
  const VecV vv = Eigen::Map<const VecV>(v.data());
  const VecV zero = VecV::Zero();
  Mat6x JF = Mat6x::Zero(6, NV), JE = Mat6x::Zero(6, NV);
  double sink = 0.0;
  py::gil_scoped_release release;
  const auto start = std::chrono::steady_clock::now();
  for (int c = 0; c < calls; ++c) {
    for (int stage = 0; stage < 4; ++stage) {
      pin::crba(km.model, km.data, qq, pin::Convention::LOCAL);
      pin::nonLinearEffects(km.model, km.data, qq, vv);
    }
    pin::forwardKinematics(km.model, km.data, qq, vv, zero);
    pin::computeJointJacobians(km.model, km.data, qq);
    pin::updateFramePlacements(km.model, km.data);
    pin::getFrameJacobian(km.model, km.data, km.fid_F, pin::LOCAL_WORLD_ALIGNED, JF);
    pin::getFrameJacobian(km.model, km.data, km.fid_E, pin::LOCAL_WORLD_ALIGNED, JE);
    sink += pin::getFrameClassicalAcceleration(km.model, km.data, km.fid_F, pin::LOCAL_WORLD_ALIGNED).linear()(0);
    sink += pin::getFrameClassicalAcceleration(km.model, km.data, km.fid_E, pin::LOCAL_WORLD_ALIGNED).linear()(0);
    sink += km.data.M(0, 0) + km.data.nle(0) + JF(0, 0) + JE(0, 0);
  }
  const auto stop = std::chrono::steady_clock::now();
  if (!std::isfinite(sink)) throw std::runtime_error("non-finite floor computation");
  return std::chrono::duration<double>(stop - start).count() / calls;
}

}  // namespace

PYBIND11_MODULE(_closed_loop, m) {
  m.doc() = "mm_pin's closed loop (plant RK4 + sensors + logging, any law of the law protocol) on Pinocchio's C++ algorithms";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  py::class_<KinematicModel>(m, "KinematicModel")
      .def(py::init<const std::vector<py::tuple>&, const py::tuple&, const py::tuple&, const RowArray&, int,
                    const std::vector<int>&, const RowArray&, const RowArray&, const RowArray&>(),
           py::arg("joints"), py::arg("frame_F"), py::arg("frame_E"), py::arg("S_pin"), py::arg("iq_root"),
           py::arg("iq"), py::arg("heading_row"), py::arg("armature"), py::arg("gravity"));
  m.def("crba_nle", &crba_nle, py::arg("model"), py::arg("q"), py::arg("v"));
  m.def("task_kinematics", &task_kinematics, py::arg("model"), py::arg("q"), py::arg("nu"));
  m.def("floor_step_seconds", &floor_step_seconds, py::arg("model"), py::arg("q"), py::arg("v"), py::arg("calls"));
  py::class_<SlipPlantModel>(m, "SlipPlantModel")
      .def(py::init<const std::vector<py::tuple>&, const RowArray&, const RowArray&, const RowArray&, const RowArray&,
                    const std::vector<int>&, const RowArray&, const std::vector<int>&, const std::vector<int>&, double,
                    double, double>(),
           py::arg("ff_joints"), py::arg("ff_armature"), py::arg("ff_gravity"), py::arg("A_pin"), py::arg("B_pin"),
           py::arg("perm"), py::arg("distribute"), py::arg("ff_iq"), py::arg("ff_iv"), py::arg("r"), py::arg("mu"),
           py::arg("stiffness"))
      .def_property_readonly("contacts", &SlipPlantModel::contacts);
  m.def("run_loop", &run_loop);
}
