// The closed loop of mm_pin.sim.simulator.Simulator.run in compiled code: one loop, any plant, any law.
//
// What this file computes is the Python loop of Simulator.run (mm_pin/sim/simulator.py) for
// the package's sensor models, any disturbance and task reference given as samples, any
// control law of the law protocol (mm_pin/laws/protocol.py) and either plant of
// mm_pin/plants: the same formulas, in the same order, on Pinocchio's own C++ algorithms
// (crba, nonLinearEffects, rnea, integrate, forwardKinematics, frame Jacobians and
// classical accelerations; called through pinocchio_calls.hpp, compiled in their own unit) instead
// of its Python bindings. No control law is written here:
// the law is called through a C function pointer (a numba cfunc compiled from the law's
// Python step) or, for a plain Python law, as a Python callable with the GIL taken; this
// file only hands it the measurement, the model quantities it declares (task position, J,
// J_dot nu, M_r, h_r on its own model), the reference sample, its state and its parameters.
//
// Every size comes from the robot's layout at run time (mm_pin/model/layout.py): nq, nv,
// the n actuators and the n_task task rows; the buffers are allocated once per run. The
// plants stand behind one interface (Plant, below), as in mm_pin/plants/base.py: the
// rolling plant's commutator-free RK4 on the reduced dynamics (mm_pin/plants/rolling.py)
// and the slip plant's semi-implicit step (mm_pin/plants/slip.py). The loop names neither.
//
// The Python side (mm_pin/sim/native.py) decides when this loop applies, samples the
// reference and the disturbance (functions of time) into arrays, allocates the logs, and
// words any divergence. The inputs come in chunks of `chunk` steps (a multiple of the
// control ratio): at the start of each later chunk the loop calls `refill(k0)`, which
// writes the inputs of steps k0 .. k0 + chunk - 1 into the same arrays, so a long run holds
// one chunk of inputs, not the whole run's. The logs keep every `log_every`-th step and
// the last one; tests/test_native_loop.py checks the loop against the Python loop to
// 1e-12. The round-off differs from the Python loop only where the operations differ:
// Eigen's LU and products instead of LAPACK's and NumPy's, glibc's atan2 instead of NumPy's.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>

#include "pinocchio_calls.hpp"

namespace py = pybind11;
namespace pin = pinocchio;

namespace {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using RowArray = py::array_t<double, py::array::c_style | py::array::forcecast>;
using OutArray = py::array_t<double, py::array::c_style>;
using Slot = std::pair<int, int>;  // (physical index, Pinocchio q index)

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

// Compile-time sizes of the hot arithmetic (M S, S^T M S, the LU of M_r, J S, the RK4 combinations): one
// source, two instantiations. AnySizes (Eigen::Dynamic) serves every robot; PackagedSizes, the packaged
// robot's (nv = 7, four actuators), is the one fixed instantiation, where it measurably pays: Eigen unrolls
// fixed-size products and the 4 x 4 LU, with no dynamic-size kernel (bench/bench_user_law.py, docs/speed.md).
// A RobotModel of those sizes takes it; tests/test_native_loop.py runs both on the packaged robot.
template <int NV, int N>
struct Sizes {
  using VecV = Eigen::Matrix<double, NV, 1>;
  using VecN = Eigen::Matrix<double, N, 1>;
  using MatVV = Eigen::Matrix<double, NV, NV>;
  using MatVN = Eigen::Matrix<double, NV, N>;
  using MatNV = Eigen::Matrix<double, N, NV>;
  using MatNN = Eigen::Matrix<double, N, N>;
  using Mat6V = Eigen::Matrix<double, 6, NV>;
  using Mat6N = Eigen::Matrix<double, 6, N>;
};
using AnySizes = Sizes<Eigen::Dynamic, Eigen::Dynamic>;
using PackagedSizes = Sizes<7, 4>;

// A buffer (sized once, on the heap) seen as an Eigen object of the sizes M: a fixed-size view when M is fixed.
template <class M, class X>
Eigen::Map<M> view(X& x) {
  return Eigen::Map<M>(x.data(), x.rows(), x.cols());
}
template <class M, class X>
Eigen::Map<const M> cview(const X& x) {
  return Eigen::Map<const M>(x.data(), x.rows(), x.cols());
}

// An LU of M_r (n x n) for each instantiation: the fixed one lives inline, the dynamic one is sized at its first use.
template <class Z>
struct Solver {
  Eigen::PartialPivLU<typename Z::MatNN> lu;
};
using Solvers = std::tuple<Solver<AnySizes>, Solver<PackagedSizes>>;

pin::SE3 se3_from(const RowArray& H) {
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

// Adds the joints (kind, parent, placement, mass, lever, inertia, axis) to `model`, in order:
// the Python model's own numbers (mm_pin.plants.compiled.joint_tuples).
void add_joints(mm_pin_loop::Model& model, const std::vector<py::tuple>& joints) {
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
    auto jid = mm_pin_loop::add_joint(model, parent, kind, axis, placement, "joint_" + std::to_string(k + 1));
    // Assigned, not appended: appending to a zero inertia rescales the lever by m (1/m).
    model.inertias[jid] = pin::Inertia(mass, Eigen::Vector3d(lever(0), lever(1), lever(2)), pin::Symmetric3(inertia));
  }
}

// A Pinocchio model rebuilt joint by joint from the Python model's own numbers (its joints,
// armature and gravity), with gravity and armature set as there.
void build_model(mm_pin_loop::Model& model, const std::vector<py::tuple>& joints, const RowArray& armature,
                 const RowArray& gravity) {
  add_joints(model, joints);
  if (armature.size() != model.nv || gravity.size() != 6)
    throw std::invalid_argument("armature must be (nv,) and gravity (6,)");
  for (int i = 0; i < model.nv; ++i) model.armature(i) = armature.data()[i];
  model.gravity = pin::Motion(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(gravity.data()));
}

Mat matrix_from(const RowArray& a, int rows, int cols, const char* name) {
  if (a.ndim() != 2 || a.shape(0) != rows || a.shape(1) != cols)
    throw std::invalid_argument(std::string(name) + " must be " + std::to_string(rows) + " x " + std::to_string(cols));
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(a.data(), rows,
                                                                                                   cols);
}

// The robot as the loop sees it (mm_pin.model.robot.MobileManipulator): its Pinocchio model,
// the constraint basis S, the map between the physical configuration and Pinocchio's
// (mm_pin.model.coordinates.Coordinates) and the task plan (mm_pin.model.dynamics.TaskPlan).
// Every buffer is sized here, once.
struct RobotModel {
  mm_pin_loop::Model model;
  mm_pin_loop::Data data;
  int nv = 0, n = 0, nq = 0, n_task = 0;
  Mat S, ST;
  std::vector<Slot> linear, angles;
  std::vector<int> v_perm;  // Pinocchio's velocity index of each physical velocity coordinate
  struct FrameRows {
    pin::FrameIndex fid;
    int row, comp, count;
  };
  std::vector<FrameRows> frames;
  int heading = -1;
  std::vector<std::array<int, 3>> posture;  // (task row, nu column, physical q index)
  Vec heading_row;
  Mat M_full;  // M at the last call of mass_matrix (both triangles)
  std::vector<Mat> J6;  // one frame Jacobian per task frame: the columns outside its chain stay 0
  // Scratch of the dynamics (sized once).
  Vec v, rhs, h, zero_v;
  Mat MS, STM, JS;
  int iq_root = 0;  // Pinocchio's q index of the planar root's x
  bool fixed_sizes = false;  // whether the arithmetic runs on PackagedSizes
  Solvers solvers;

  RobotModel(const std::vector<py::tuple>& joints, const RowArray& armature, const RowArray& gravity,
             const std::vector<py::tuple>& task_frames, const RowArray& S_pin, const std::vector<Slot>& linear_,
             const std::vector<Slot>& angles_, const std::vector<int>& v_perm_, int n_task_,
             const std::vector<std::array<int, 4>>& frame_rows, int heading_, const std::vector<std::array<int, 3>>& posture_,
             const RowArray& heading_row_, bool allow_fixed_sizes) {
    build_model(model, joints, armature, gravity);
    // The task frames (F, E) as Pinocchio frames on the rebuilt model: (parent joint, placement).
    std::vector<pin::FrameIndex> fids;
    for (std::size_t i = 0; i < task_frames.size(); ++i) {
      const py::tuple& f = task_frames[i];
      fids.push_back(mm_pin_loop::add_frame(model, "task_" + std::to_string(i), f[0].cast<pin::JointIndex>(),
                                            se3_from(f[1].cast<RowArray>())));
    }
    mm_pin_loop::make_data(model, data);
    nv = model.nv;
    n = static_cast<int>(S_pin.ndim() == 2 ? S_pin.shape(1) : 0);
    S = matrix_from(S_pin, nv, n, "S_pin");
    ST = S.transpose();
    linear = linear_;
    angles = angles_;
    nq = static_cast<int>(linear.size() + angles.size());
    v_perm = v_perm_;
    if (static_cast<int>(v_perm.size()) != nv || nq != nv) throw std::invalid_argument("bad coordinates");
    for (const auto& s : linear)
      if (s.first < 0 || s.first >= nq || s.second < 0 || s.second >= model.nq) throw std::invalid_argument("bad slot");
    for (const auto& s : angles)
      if (s.first < 0 || s.first >= nq || s.second < 0 || s.second + 1 >= model.nq) throw std::invalid_argument("bad slot");
    n_task = n_task_;
    for (const auto& r : frame_rows) {
      if (r[0] < 0 || r[0] >= static_cast<int>(fids.size()) || r[1] + r[3] > n_task || r[2] + r[3] > 3)
        throw std::invalid_argument("bad task frame rows");
      frames.push_back({fids[r[0]], r[1], r[2], r[3]});
    }
    heading = heading_;
    posture = posture_;
    if (heading_row_.size() != n) throw std::invalid_argument("heading_row must be (n,)");
    heading_row = Eigen::Map<const Vec>(heading_row_.data(), n);
    M_full = Mat::Zero(nv, nv);
    J6.assign(frames.size(), Mat::Zero(6, nv));
    v = Vec::Zero(nv);
    zero_v = Vec::Zero(nv);
    rhs = Vec::Zero(n);
    h = Vec::Zero(nv);
    MS = Mat::Zero(nv, n);
    STM = Mat::Zero(n, nv);
    JS = Mat::Zero(6, n);
    fixed_sizes = allow_fixed_sizes && nv == PackagedSizes::VecV::RowsAtCompileTime &&
                  n == PackagedSizes::VecN::RowsAtCompileTime;
    bool found = false;
    for (const auto& s : linear)
      if (s.first == 0) {
        iq_root = s.second;
        found = true;
      }
    if (!found) throw std::invalid_argument("the platform's x has no slot");
  }

  // Physical configuration to Pinocchio's (Coordinates.to_pin).
  void to_pin(const double* q, Vec& q_pin) const {
    for (const auto& s : linear) q_pin(s.second) = q[s.first];
    for (const auto& s : angles) {
      q_pin(s.second) = std::cos(q[s.first]);
      q_pin(s.second + 1) = std::sin(q[s.first]);
    }
  }

  // The physical configuration after a step, its angles continued from `phys` (Coordinates.unwrap).
  void unwrap(const Vec& q_pin, std::vector<double>& phys) const {
    for (const auto& s : linear) phys[s.first] = q_pin(s.second);
    for (const auto& s : angles) {
      const double w = std::atan2(q_pin(s.second + 1), q_pin(s.second));
      const double p = phys[s.first];
      phys[s.first] = p + py_mod(w - p + PI, TWO_PI) - PI;
    }
  }

  // Calls f(Z{}) with the sizes this robot's arithmetic runs on (PackagedSizes or AnySizes).
  template <class F>
  void sized(F&& f) {
    if (fixed_sizes)
      f(PackagedSizes{});
    else
      f(AnySizes{});
  }

  // M (nv, nv) at q, both triangles (crba fills the upper one; the Python binding mirrors it too).
  const Mat& mass_matrix(const Vec& q) {
    mm_pin_loop::crba(model, data, q);
    M_full = data.M;
    M_full.triangularView<Eigen::StrictlyLower>() = M_full.transpose().triangularView<Eigen::StrictlyLower>();
    return M_full;
  }

  const Vec& nonlinear_effects(const Vec& q, const Vec& vel) {
    h = mm_pin_loop::nonlinear_effects(model, data, q, vel);
    return h;
  }

  // M_r = S^T (M S) and the reduced acceleration under tau_total at (q, v = S nu) (the rolling plant's forward dynamics).
  void accel_v(const Vec& q, const Vec& vel, const Vec& tau_total, Vec& nu_dot, Mat& M_r) {
    sized([&](auto z) {
      using Z = decltype(z);
      const auto S_ = cview<typename Z::MatVN>(S);
      const auto ST_ = cview<typename Z::MatNV>(ST);
      auto MS_ = view<typename Z::MatVN>(MS);
      auto M_r_ = view<typename Z::MatNN>(M_r);
      auto rhs_ = view<typename Z::VecN>(rhs);
      MS_.noalias() = cview<typename Z::MatVV>(mass_matrix(q)) * S_;
      M_r_.noalias() = ST_ * MS_;
      rhs_ = cview<typename Z::VecN>(tau_total);
      rhs_.noalias() -= ST_ * cview<typename Z::VecV>(nonlinear_effects(q, vel));
      auto& lu = std::get<Solver<Z>>(solvers).lu;
      lu.compute(M_r_);
      view<typename Z::VecN>(nu_dot) = lu.solve(rhs_);
    });
  }

  void accel(const Vec& q, const Vec& nu, const Vec& tau_total, Vec& nu_dot, Mat& M_r) {
    sized([&](auto z) {
      using Z = decltype(z);
      view<typename Z::VecV>(v).noalias() = cview<typename Z::MatVN>(S) * cview<typename Z::VecN>(nu);
    });
    accel_v(q, v, tau_total, nu_dot, M_r);
  }

  // M_r (symmetrised) and h_r at (q, nu) (mm_pin.model.dynamics.reduced_dynamics): the law's model quantities,
  // in that function's order of products, (S^T M) S.
  void reduced_dynamics(const Vec& q, const Vec& nu, Mat& M_r, Vec& h_r) {
    sized([&](auto z) {
      using Z = decltype(z);
      const auto S_ = cview<typename Z::MatVN>(S);
      const auto ST_ = cview<typename Z::MatNV>(ST);
      auto STM_ = view<typename Z::MatNV>(STM);
      auto M_r_ = view<typename Z::MatNN>(M_r);
      STM_.noalias() = ST_ * cview<typename Z::MatVV>(mass_matrix(q));
      M_r_.noalias() = STM_ * S_;
      for (int i = 0; i < n; ++i)  // 0.5 (M_r + M_r^T), in place (the diagonal stays as it is: 0.5 (x + x) = x)
        for (int j = i + 1; j < n; ++j) {
          const double m = 0.5 * (M_r_(i, j) + M_r_(j, i));
          M_r_(i, j) = m;
          M_r_(j, i) = m;
        }
      view<typename Z::VecV>(v).noalias() = S_ * cview<typename Z::VecN>(nu);
      view<typename Z::VecN>(h_r).noalias() = ST_ * cview<typename Z::VecV>(nonlinear_effects(q, v));
    });
  }

  // Task position, Jacobian J (n_task, n) and J_dot nu (mm_pin.model.dynamics.task_kinematics).
  void task_kinematics(const Vec& q, const Vec& nu, const double* phys, Vec& p, Mat& J, Vec& Jdot_nu) {
    sized([&](auto z) {
      using Z = decltype(z);
      const auto S_ = cview<typename Z::MatVN>(S);
      view<typename Z::VecV>(v).noalias() = S_ * cview<typename Z::VecN>(nu);
      mm_pin_loop::motion_and_jacobians(model, data, q, v, zero_v);
      J.setZero();
      Jdot_nu.setZero();
      auto JS_ = view<typename Z::Mat6N>(JS);
      for (std::size_t f = 0; f < frames.size(); ++f) {
        const auto& r = frames[f];
        mm_pin_loop::frame_jacobian(model, data, r.fid, J6[f]);
        const auto J6_ = cview<typename Z::Mat6V>(J6[f]);
        JS_.noalias() = J6_ * S_;
        J.middleRows(r.row, r.count) = JS_.middleRows(r.comp, r.count);
        const Eigen::Vector3d a = mm_pin_loop::frame_classical_acceleration(model, data, r.fid);
        for (int c = 0; c < r.count; ++c) Jdot_nu(r.row + c) = a(r.comp + c);
      }
    });
    frame_positions(phys, p);
    if (heading >= 0) J.row(heading) = heading_row.transpose();
    for (const auto& r : posture) J(r[0], r[1]) = 1.0;
  }

  // The task position alone (mm_pin.model.dynamics.task_position) at Pinocchio's q and the physical phys.
  void task_position(const Vec& q, const double* phys, Vec& p) {
    mm_pin_loop::placements(model, data, q);
    frame_positions(phys, p);
  }

  // The task rows of p from the joint placements of the last forward kinematics: the frames' origins, the
  // heading and the posture rows (read from the physical configuration phys).
  void frame_positions(const double* phys, Vec& p) {
    for (const auto& r : frames) {
      const Eigen::Vector3d x = mm_pin_loop::frame_position(model, data, r.fid);
      for (int c = 0; c < r.count; ++c) p(r.row + c) = x(r.comp + c);
    }
    if (heading >= 0) p(heading) = phys[2];
    for (const auto& r : posture) p(r[0]) = phys[r[2]];
  }
};

// ------------------------------------------------------------------------------------ plants
// A plant the loop integrates (mm_pin/plants/base.py): its state, what the sensors read, its step.
struct Plant {
  virtual ~Plant() = default;
  virtual RobotModel& robot() = 0;
  // Begin at the physical q (nq) and nu (n) under the total torque tau_total, stepping by dt.
  virtual void start(const double* q, const Vec& nu, const Vec& tau_total, double dt) = 0;
  virtual const std::vector<double>& configuration() const = 0;
  virtual const Vec& velocity() const = 0;
  virtual const Vec& measured_acceleration() const = 0;
  virtual void command(const Vec& tau_old, const Vec& tau_new) = 0;
  // Step k: the acceleration to log (a_log) and the plant's signals at t; then move on unless `last`.
  // d_mid, d_end: the disturbance at t + dt/2 and t + dt; tau_d: at t.
  virtual void advance(const Vec& tau, const Vec& tau_d, const double* d_mid, const double* d_end, bool last,
                       Vec& a_log) = 0;
  virtual bool finite() const = 0;
  virtual void settle(const Vec& total) = 0;
  virtual int n_signals() const { return 0; }
  virtual void signals(double* /*out*/) const {}
};

// mm_pin.plants.loads.SupportLoads.normal_forces_full: the normal loads (n_contacts) of the robot at a planar
// motion, by Pinocchio's rnea on the robot rebuilt on a free-flyer root (built here from its joints). One definition
// for both plants: the slip plant's friction reads them, the rolling plant logs them.
struct GroundLoads {
  mm_pin_loop::Model ff;
  mm_pin_loop::Data ff_data;
  Mat distribute;                // (n_contacts, 3): N from (sum N, sum x N, sum y N)
  std::vector<int> ff_iq, ff_iv;  // free-flyer q and v index of each actuated joint
  std::vector<char> ff_angle;    // whether it is stored as (cos, sin) there
  std::vector<Slot> act_slot;    // its slot in the plant's Pinocchio q
  std::vector<char> act_angle;
  double r = 0.0;                // height of the platform frame above the ground
  Vec qf, vf, af, N;             // the free-flyer state, reused from call to call, and the loads

  GroundLoads(const RobotModel& km, const std::vector<py::tuple>& ff_joints, const RowArray& ff_armature,
              const RowArray& ff_gravity, const RowArray& distribute_, const std::vector<int>& ff_iq_,
              const std::vector<int>& ff_iv_, const std::vector<bool>& ff_angle_, double r_) {
    build_model(ff, ff_joints, ff_armature, ff_gravity);
    const int n = km.n;
    if (ff.nv != km.nv + 3) throw std::invalid_argument("the loads' model must be the robot on a free-flyer (nv + 3)");
    mm_pin_loop::make_data(ff, ff_data);
    qf = Vec::Zero(ff.nq);
    vf = Vec::Zero(ff.nv);
    af = Vec::Zero(ff.nv);
    if (distribute_.ndim() != 2 || distribute_.shape(1) != 3) throw std::invalid_argument("distribute is (n, 3)");
    distribute = matrix_from(distribute_, static_cast<int>(distribute_.shape(0)), 3, "distribute");
    if (static_cast<int>(ff_iq_.size()) != n || static_cast<int>(ff_iv_.size()) != n ||
        static_cast<int>(ff_angle_.size()) != n)
      throw std::invalid_argument("free-flyer indices: one per actuator");
    ff_iq = ff_iq_;
    ff_iv = ff_iv_;
    ff_angle.assign(ff_angle_.begin(), ff_angle_.end());
    // Each actuated joint's slot in the plant's q (physical index 3 + j).
    act_slot.assign(n, Slot(-1, -1));
    act_angle.assign(n, 0);
    for (const auto& s : km.linear)
      if (s.first >= 3) act_slot[s.first - 3] = s;
    for (const auto& s : km.angles)
      if (s.first >= 3) {
        act_slot[s.first - 3] = s;
        act_angle[s.first - 3] = 1;
      }
    r = r_;
    N = Vec::Zero(distribute.rows());
  }

  int contacts() const { return static_cast<int>(distribute.rows()); }

  // N at the state q, v and acceleration a (Pinocchio's order) of the robot km.
  void at(const RobotModel& km, const Vec& q, const Vec& v, const Vec& a) {
    const auto& perm = km.v_perm;
    const int ip = km.iq_root;
    const double phi = std::atan2(q(ip + 3), q(ip + 2));
    // Every entry the rnea reads is set below but the free-flyer's roll, pitch, height and their rates, which stay 0.
    qf(0) = q(ip);
    qf(1) = q(ip + 1);
    qf(5) = std::sin(0.5 * phi);
    qf(6) = std::cos(0.5 * phi);
    vf(0) = v(perm[0]);
    vf(1) = v(perm[1]);
    vf(5) = v(perm[2]);
    af(0) = a(perm[0]);
    af(1) = a(perm[1]);
    af(5) = a(perm[2]);
    for (int j = 0; j < km.n; ++j) {
      const Slot& s = act_slot[j];
      const double value = act_angle[j] ? std::atan2(q(s.second + 1), q(s.second)) : q(s.second);
      if (ff_angle[j]) {
        qf(ff_iq[j]) = std::cos(value);
        qf(ff_iq[j] + 1) = std::sin(value);
      } else {
        qf(ff_iq[j]) = value;
      }
      vf(ff_iv[j]) = v(perm[3 + j]);
      af(ff_iv[j]) = a(perm[3 + j]);
    }
    const Eigen::Matrix<double, 6, 1> W = mm_pin_loop::rnea(ff, ff_data, qf, vf, af).head<6>();
    const Eigen::Vector3d resultant(W(2), -W(4) - r * W(0), W(3) - r * W(1));
    N.noalias() = distribute * resultant;
  }
};

// mm_pin.plants.rolling.RollingPlant: the commutator-free RK4 of mm_pin.plants.kernels.PlantKernel.
struct RollingPlant : Plant {
  std::shared_ptr<RobotModel> km;
  double h = 0.0;
  Vec q_pin, nu, nu_dot, a1, q_next, nu_next, total_mid, total_end;
  Mat M_r;
  bool commanded = false;
  std::vector<double> phys;
  // RK4 scratch
  Vec inc1, v2, v3, v4, nu2, nu3, nu4, a2, a3, a4, q2, q3, q4, qa, w1, w2, dq, tmp_n;
  Mat M_r_stage;
  Solvers solvers;
  // The support loads and constraint forces logged at every step (mm_pin.plants.rolling.RollingPlant(loads=...)),
  // or none: N by GroundLoads; lambda (lateral, long L, long R) = (A A^T)^-1 A (M S nu_dot + h - B tau_total)
  // (mm_pin.model.dynamics.constraint_forces), with M S and h those of the step's start (the last accel).
  std::unique_ptr<GroundLoads> loads;
  Eigen::Matrix<double, 3, Eigen::Dynamic> A;
  Mat B;
  Eigen::PartialPivLU<Eigen::Matrix3d> AAT;
  Vec v_load, a_load, residual;
  Eigen::Vector3d lam = Eigen::Vector3d::Zero();

  RollingPlant(std::shared_ptr<RobotModel> model, const std::vector<py::tuple>& ff_joints,
               const RowArray& ff_armature, const RowArray& ff_gravity, const RowArray& A_pin, const RowArray& B_pin,
               const RowArray& distribute_, const std::vector<int>& ff_iq_, const std::vector<int>& ff_iv_,
               const std::vector<bool>& ff_angle_, double r_)
      : RollingPlant(std::move(model)) {
    loads = std::make_unique<GroundLoads>(*km, ff_joints, ff_armature, ff_gravity, distribute_, ff_iq_, ff_iv_,
                                          ff_angle_, r_);
    A = matrix_from(A_pin, 3, km->nv, "A_pin");
    B = matrix_from(B_pin, km->nv, km->n, "B_pin");
    AAT.compute(A * A.transpose());
    for (Vec* x : {&v_load, &a_load, &residual}) *x = Vec::Zero(km->nv);
  }

  explicit RollingPlant(std::shared_ptr<RobotModel> model) : km(std::move(model)) {
    const int n = km->n, nv = km->nv, nqp = km->model.nq;
    for (Vec* x : {&nu, &nu_dot, &a1, &nu_next, &total_mid, &total_end, &nu2, &nu3, &nu4, &a2, &a3, &a4, &tmp_n})
      *x = Vec::Zero(n);
    for (Vec* x : {&inc1, &v2, &v3, &v4, &w1, &w2, &dq}) *x = Vec::Zero(nv);
    for (Vec* x : {&q_pin, &q_next, &q2, &q3, &q4, &qa}) *x = Vec::Zero(nqp);
    M_r = Mat::Zero(n, n);
    M_r_stage = Mat::Zero(n, n);
    phys.assign(km->nq, 0.0);
  }

  RobotModel& robot() override { return *km; }
  int n_signals() const override { return loads ? loads->contacts() + 3 : 0; }

  void signals(double* out) const override {
    if (!loads) return;
    const int c = loads->contacts();
    for (int i = 0; i < c; ++i) out[i] = loads->N(i);
    for (int i = 0; i < 3; ++i) out[c + i] = lam(i);
  }

  void start(const double* q, const Vec& nu0, const Vec& tau_total, double dt) override {
    h = dt;
    km->to_pin(q, q_pin);
    std::copy(q, q + km->nq, phys.begin());
    nu = nu0;
    km->accel(q_pin, nu, tau_total, nu_dot, M_r);
    commanded = false;
  }

  const std::vector<double>& configuration() const override { return phys; }
  const Vec& velocity() const override { return nu; }
  const Vec& measured_acceleration() const override { return nu_dot; }

  void command(const Vec& tau_old, const Vec& tau_new) override {
    km->sized([&](auto z) {
      using Z = decltype(z);
      using VN = typename Z::VecN;
      auto tmp = view<VN>(tmp_n);
      tmp = cview<VN>(tau_new) - cview<VN>(tau_old);
      auto& lu = std::get<Solver<Z>>(solvers).lu;
      lu.compute(cview<typename Z::MatNN>(M_r));
      view<VN>(a1) = cview<VN>(nu_dot) + lu.solve(tmp);
    });
    commanded = true;
  }

  void advance(const Vec& tau, const Vec& tau_d, const double* d_mid, const double* d_end, bool last,
               Vec& a_log) override {
    if (!commanded) a1 = nu_dot;
    commanded = false;
    a_log = a1;
    if (loads) {
      v_load.noalias() = km->S * nu;
      a_load.noalias() = km->S * a1;
      loads->at(*km, q_pin, v_load, a_load);
      residual = km->h;  // M S and h at (q_pin, S nu): the accel of start or settle, the last before this step
      residual.noalias() += km->MS * a1;
      residual.noalias() -= B * (tau + tau_d);
      lam = AAT.solve(A * residual);
    }
    if (last) return;
    const int n = km->n;
    total_mid = tau + Eigen::Map<const Vec>(d_mid, n);
    total_end = tau + Eigen::Map<const Vec>(d_end, n);
    km->sized([&](auto z) { rk4_step<decltype(z)>(); });
  }

  template <class Z>
  void rk4_step() {
    using VN = typename Z::VecN;
    using VV = typename Z::VecV;
    const mm_pin_loop::Model& model = km->model;
    const auto S = cview<typename Z::MatVN>(km->S);
    auto inc1_ = view<VV>(inc1), v2_ = view<VV>(v2), v3_ = view<VV>(v3), v4_ = view<VV>(v4);
    auto w1_ = view<VV>(w1), w2_ = view<VV>(w2), dq_ = view<VV>(dq);
    auto nu_ = view<VN>(nu), nu2_ = view<VN>(nu2), nu3_ = view<VN>(nu3), nu4_ = view<VN>(nu4);
    auto a1_ = view<VN>(a1), a2_ = view<VN>(a2), a3_ = view<VN>(a3), a4_ = view<VN>(a4);
    auto tmp_ = view<VN>(tmp_n);
    const double hh = 0.5 * h;
    const double c = h * h / 12.0;
    inc1_.noalias() = (hh * S) * nu_;  // h/2 S nu_1
    mm_pin_loop::integrate(model, q_pin, inc1, q2);
    nu2_ = nu_ + hh * a1_;
    v2_.noalias() = S * nu2_;
    km->accel_v(q2, v2, total_mid, a2, M_r_stage);

    dq_ = hh * v2_;
    mm_pin_loop::integrate(model, q_pin, dq, q3);
    nu3_ = nu_ + hh * a2_;
    v3_.noalias() = S * nu3_;
    km->accel_v(q3, v3, total_mid, a3, M_r_stage);

    dq_ = h * v3_ - inc1_;
    mm_pin_loop::integrate(model, q2, dq, q4);  // h S (nu_3 - nu_1 / 2)
    nu4_ = nu_ + h * a3_;               // = nu_2 + h (a_3 - a_1 / 2)
    v4_.noalias() = S * nu4_;
    km->accel_v(q4, v4, total_end, a4, M_r_stage);

    // The two configuration increments and the velocity update of the Python kernel's K.
    tmp_ = c * (a1_ + a2_ - a3_);
    w1_ = inc1_;
    w1_.noalias() += S * tmp_;
    tmp_ = c * (a1_ + a2_ + 3.0 * a3_);
    w2_ = inc1_;
    w2_.noalias() += S * tmp_;
    mm_pin_loop::integrate(model, q_pin, w1, qa);
    mm_pin_loop::integrate(model, qa, w2, q_next);
    view<VN>(nu_next) = nu_ + (h / 6.0) * (a1_ + 2.0 * a2_ + 2.0 * a3_ + a4_);
  }

  bool finite() const override { return nu_next.allFinite() && q_next.allFinite(); }

  void settle(const Vec& total) override {
    q_pin.swap(q_next);
    nu.swap(nu_next);
    km->unwrap(q_pin, phys);
    km->accel(q_pin, nu, total, nu_dot, M_r);
  }
};

// mm_pin.plants.slip.SlipPlant: the platform a free planar body, the wheel-ground forces a
// regularised Coulomb law on the dynamic normal loads of mm_pin/plants/loads.py
// (SupportLoads.normal_forces_full), one semi-implicit Euler step linearly implicit in the
// friction. The same formulas in the same order; the loads' free-flyer model is built here.
struct SlipPlant : Plant {
  std::shared_ptr<RobotModel> km;
  GroundLoads loads;
  Eigen::Matrix<double, 3, Eigen::Dynamic> A;  // slip velocities (lateral, long L, long R) from v, Pinocchio's order
  Mat AT, B;                                    // B: actuators -> generalised forces, Pinocchio's order
  double mu = 0.0, k = 0.0, h = 0.0;
  Vec q_pin, v_pin, a_pin, q_next, v_next, a_next, nu, a_meas, rhs, dv, dq;
  Eigen::Vector3d s_now = Eigen::Vector3d::Zero(), vp_now = Eigen::Vector3d::Zero();
  Mat lhs;
  Eigen::PartialPivLU<Mat> lu;
  std::vector<double> phys;

  SlipPlant(std::shared_ptr<RobotModel> model, const std::vector<py::tuple>& ff_joints, const RowArray& ff_armature,
            const RowArray& ff_gravity, const RowArray& A_pin, const RowArray& B_pin, const RowArray& distribute_,
            const std::vector<int>& ff_iq_, const std::vector<int>& ff_iv_, const std::vector<bool>& ff_angle_,
            double r_, double mu_, double k_)
      : km(std::move(model)),
        loads(*km, ff_joints, ff_armature, ff_gravity, distribute_, ff_iq_, ff_iv_, ff_angle_, r_) {
    const int nv = km->nv, n = km->n;
    A = matrix_from(A_pin, 3, nv, "A_pin");
    AT = A.transpose();
    B = matrix_from(B_pin, nv, n, "B_pin");
    mu = mu_;
    k = k_;
    for (Vec* x : {&v_pin, &a_pin, &v_next, &a_next, &rhs, &dv, &dq}) *x = Vec::Zero(nv);
    q_pin = Vec::Zero(km->model.nq);
    q_next = Vec::Zero(km->model.nq);
    nu = Vec::Zero(n);
    a_meas = Vec::Zero(n);
    lhs = Mat::Zero(nv, nv);
    lu = Eigen::PartialPivLU<Mat>(nv);
    phys.assign(km->nq, 0.0);
  }

  RobotModel& robot() override { return *km; }
  int contacts() const { return loads.contacts(); }
  int n_signals() const override { return 6 + contacts(); }

  void signals(double* out) const override {
    for (int i = 0; i < 3; ++i) {
      out[i] = vp_now(i);
      out[3 + i] = s_now(i);
    }
    for (int i = 0; i < contacts(); ++i) out[6 + i] = loads.N(i);
  }

  // SlipModel.wheel_force: the force (2,) at slip s (2,) and load N, and its Jacobian (2, 2).
  void wheel_force(const Eigen::Vector2d& s, double load, Eigen::Vector2d& F, Eigen::Matrix2d& J) const {
    if (load <= 0.0) {
      F.setZero();
      J.setZero();
      return;
    }
    const double c = mu * load;
    const double eps = c / k;
    const double rho = std::sqrt(s.dot(s) + eps * eps);
    F = -c * s / rho;
    J = -c * (Eigen::Matrix2d::Identity() / rho - (s * s.transpose()) / std::pow(rho, 3.0));
  }

  void start(const double* q, const Vec& nu0, const Vec& /*tau_total*/, double dt) override {
    h = dt;
    km->to_pin(q, q_pin);
    std::copy(q, q + km->nq, phys.begin());
    v_pin.noalias() = km->S * nu0;  // a rolling start
    a_pin.setZero();                // at rest acceleration
    refresh();
  }

  void refresh() {
    const auto& perm = km->v_perm;
    for (int j = 0; j < km->n; ++j) {
      nu(j) = v_pin(perm[3 + j]);
      a_meas(j) = a_pin(perm[3 + j]);
    }
    for (int i = 0; i < 3; ++i) vp_now(i) = v_pin(perm[i]);
  }

  const std::vector<double>& configuration() const override { return phys; }
  const Vec& velocity() const override { return nu; }
  const Vec& measured_acceleration() const override { return a_meas; }
  void command(const Vec& /*tau_old*/, const Vec& /*tau_new*/) override {}

  // One step from (q, v) under tau + tau_d with the last step's acceleration: the next state,
  // its acceleration, the slip at the start and the normal loads there (the last step too: its acceleration is logged).
  void advance(const Vec& tau, const Vec& tau_d, const double* /*d_mid*/, const double* /*d_end*/, bool /*last*/,
               Vec& a_log) override {
    const Mat& Mq = km->mass_matrix(q_pin);
    const Vec& hq = km->nonlinear_effects(q_pin, v_pin);
    loads.at(*km, q_pin, v_pin, a_pin);
    const Vec& N = loads.N;
    s_now.noalias() = A * v_pin;
    Eigen::Vector2d FL, FR;
    Eigen::Matrix2d JL, JR;
    wheel_force(Eigen::Vector2d(s_now(1), s_now(0)), N(0), FL, JL);  // wheel L: (long, lat) = (s1, s0)
    wheel_force(Eigen::Vector2d(s_now(2), s_now(0)), N(1), FR, JR);  // wheel R: (s2, s0)
    const Eigen::Vector3d lam(FL(1) + FR(1), FL(0), FR(0));
    Eigen::Matrix3d D = Eigen::Matrix3d::Zero();
    D(0, 0) = JL(1, 1) + JR(1, 1);
    D(0, 1) = JL(1, 0);
    D(0, 2) = JR(1, 0);
    D(1, 0) = JL(0, 1);
    D(1, 1) = JL(0, 0);
    D(2, 0) = JR(0, 1);
    D(2, 2) = JR(0, 0);
    lhs = Mq - h * (AT * D * A);
    rhs = h * (B * (tau + tau_d) - hq + AT * lam);
    lu.compute(lhs);
    dv = lu.solve(rhs);
    v_next = v_pin + dv;
    dq = v_next * h;
    mm_pin_loop::integrate(km->model, q_pin, dq, q_next);
    a_next = dv / h;
    const auto& perm = km->v_perm;
    for (int j = 0; j < km->n; ++j) a_log(j) = a_next(perm[3 + j]);
  }

  bool finite() const override { return v_next.allFinite() && q_next.allFinite(); }

  void settle(const Vec& /*total*/) override {
    q_pin.swap(q_next);
    v_pin.swap(v_next);
    a_pin.swap(a_next);
    km->unwrap(q_pin, phys);
    refresh();
  }
};

enum Status : int { COMPLETED = 0, BOUND = 1, TAU_NOT_FINITE = 2, STATE_NOT_FINITE = 3, LAW_BAD_OUTPUT = 4 };
enum SensorKind : int { IDEAL = 0, ACTUATOR = 1 };
enum AccelKind : int { ACC_TRUE = 0, ACC_ACCELEROMETER = 1, ACC_ENCODER = 2 };

// ActuatorSensors (mm_pin.sensors) over one run: current x Ktn x gear with noise, range and
// quantisation; true, noisy or encoder-differenced acceleration; first-order filter; delay.
// The delay line and the encoder's last three angles are rings sized once.
struct ActuatorSensorModel {
  int n = 0;
  double k = 1.0, alpha = 1.0, Ts = 1.0;
  double current_noise = 0.0, current_lsb = 0.0, current_range = -1.0;  // range < 0: none
  int accel_kind = ACC_TRUE;
  double accel_noise = 0.0, encoder_step = 1.0;
  int extra_delay = 0;
  const double* z = nullptr;  // standard normal draws, z_per_sample per sample, current first
  int z_per_sample = 0;

  bool have_filtered = false;
  Vec f_tau, f_acc, current, tau, accel;
  std::vector<Vec> ring_tau, ring_acc;  // the filtered values of the last extra_delay + 1 samples
  int ring_size = 0, ring_next = 0;
  std::vector<Vec> angles;  // the last three quantised angle vectors
  int angle_count = 0;

  void size(int n_) {
    n = n_;
    for (Vec* x : {&f_tau, &f_acc, &current, &tau, &accel}) *x = Vec::Zero(n);
    ring_tau.assign(extra_delay + 1, Vec::Zero(n));
    ring_acc.assign(extra_delay + 1, Vec::Zero(n));
    angles.assign(3, Vec::Zero(n));
  }

  void measure(std::int64_t sample, const std::vector<double>& q, const Vec& tau_true, const Vec& accel_true,
               Vec& tau_out, Vec& accel_out) {
    const double* zs = z == nullptr ? nullptr : z + sample * z_per_sample;  // sample: index within the chunk
    int used = 0;
    current = tau_true / k;
    if (current_noise > 0.0) {
      for (int i = 0; i < n; ++i) current(i) = current(i) + (0.0 + current_noise * zs[used + i]);
      used += n;
    }
    if (current_range >= 0.0) current = current.cwiseMax(-current_range).cwiseMin(current_range);
    if (current_lsb > 0.0) {
      for (int i = 0; i < n; ++i) current(i) = std::nearbyint(current(i) / current_lsb) * current_lsb;
    }
    tau = k * current;
    if (accel_kind == ACC_ENCODER) {
      // The angles of the samples k - 2, k - 1, k in angles[(count - 3 + i) % 3].
      Vec& quantised = angles[angle_count % 3];
      for (int i = 0; i < n; ++i) quantised(i) = std::nearbyint(q[3 + i] / encoder_step) * encoder_step;
      ++angle_count;
      if (angle_count >= 3) {
        const Vec& a0 = angles[(angle_count - 3) % 3];
        const Vec& a1 = angles[(angle_count - 2) % 3];
        const Vec& a2 = angles[(angle_count - 1) % 3];
        accel = (a2 - 2.0 * a1 + a0) / std::pow(Ts, 2.0);
      } else {
        accel.setZero();
      }
    } else {
      accel = accel_true;
      if (accel_kind == ACC_ACCELEROMETER && accel_noise > 0.0) {
        for (int i = 0; i < n; ++i) accel(i) = accel(i) + (0.0 + accel_noise * zs[used + i]);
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
    // The delay line: the value of extra_delay samples ago (the oldest held), or the first while it fills.
    ring_tau[ring_next] = f_tau;
    ring_acc[ring_next] = f_acc;
    ring_next = (ring_next + 1) % (extra_delay + 1);
    if (ring_size < extra_delay + 1) ++ring_size;
    const int oldest = ring_size < extra_delay + 1 ? 0 : ring_next;
    tau_out = ring_tau[oldest];
    accel_out = ring_acc[oldest];
  }
};

// A log the loop writes into: it must be the caller's own float64, C-ordered, writeable
// array (a converted copy would swallow the writes).
double* data_of(py::array a, std::int64_t rows, std::int64_t cols, const char* name) {
  const bool ok = a.dtype().is(py::dtype::of<double>()) && (a.flags() & py::array::c_style) && a.writeable() &&
                  a.ndim() == (cols > 0 ? 2 : 1) && a.shape(0) >= rows && (cols == 0 || a.shape(1) == cols);
  if (!ok) throw std::invalid_argument(std::string(name) + " must be a writeable C-ordered float64 array of " +
                                       std::to_string(rows) + " x " + std::to_string(cols));
  return static_cast<double*>(a.mutable_data());
}

double* entry(const py::dict& d, const char* key, std::int64_t rows, std::int64_t cols) {
  if (!d.contains(key)) throw std::invalid_argument(std::string("missing array ") + key);
  return data_of(d[key].cast<py::array>(), rows, cols, key);
}

// The law protocol's C ABI (mm_pin/laws/compile.py): returns 0, or 1 when the step's
// outputs do not have the declared sizes. p is the parameters, then the law's workspace, which it writes.
using LawFn = std::int32_t (*)(double t, const double* y, const double* mq, const double* ref, const double* x,
                               std::int64_t n_x, double* p, std::int64_t n_p, double* tau, double* x_next,
                               double* sig, std::int64_t n_sig);

// A law: a function pointer, or a Python callable (the protocol's call on the flat buffers,
// mm_pin.sim.native) that gets the same buffers as NumPy arrays (created once, refilled before each call).
struct LawCall {
  LawFn fn = nullptr;
  py::object step;
  py::object y_arr, mq_arr, ref_arr, x_arr, p_arr;
  std::int64_t n_tau = 0, n_x = 0, n_p = 0, n_sig = 0;

  // Fills tau, x_next and sig; returns the status (COMPLETED or LAW_BAD_OUTPUT). Without the GIL.
  int call(double t, const double* y, const double* mq, const double* ref, const double* x, double* p,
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
    if (!a || !b || !c || a.ndim() != 1 || b.ndim() != 1 || c.ndim() != 1 || a.size() != n_tau || b.size() != n_x ||
        c.size() != n_sig)
      return LAW_BAD_OUTPUT;
    std::copy(a.data(), a.data() + n_tau, tau);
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
// steps, and at the step after a law's sample once 50 ms have passed since the last check (a
// slow law). Either, or a Python law, may raise: the exception leaves the loop and reaches the
// caller.
//
// `law` holds the law's buffers y, mq, ref, x (the law's state, initial on entry, final on
// return) and p, and its address or Python step; `ctrl` computes its model quantities.
// `inputs` holds the sampled reference, disturbance (mid-step, end of step, at each step)
// and sensor noise of one chunk, and `refill`; `logs` the arrays the run is logged into.
py::tuple run_loop(Plant& plant, RobotModel& ctrl, const py::dict& cfg, const py::dict& law_buffers,
                   const py::dict& inputs, const py::dict& logs, const py::object& callback) {
  RobotModel& km = plant.robot();
  const int nq = km.nq, n = km.n, n_task = ctrl.n_task;
  if (ctrl.n != n || ctrl.nq != nq) throw std::invalid_argument("the law's model and the plant have other sizes");
  const int y_size = nq + 3 * n;
  const int mq_size = n_task * (2 + n) + n * (n + 1);
  const int ref_size = 3 * n_task;
  auto n_steps = cfg["n"].cast<std::int64_t>();  // the last step is n - 1; refill may end the run earlier
  const auto n_total = cfg["n_total"].cast<std::int64_t>();
  const auto chunk = cfg["chunk"].cast<std::int64_t>();
  const auto log_every = cfg["log_every"].cast<std::int64_t>();
  const auto n_log = cfg["n_log"].cast<std::int64_t>();
  const auto ratio = cfg["ratio"].cast<std::int64_t>();
  const auto h = cfg["dt"].cast<double>();
  const auto nu_max = cfg["nu_max"].cast<double>();
  const auto check_limits = cfg["check_limits"].cast<bool>();
  const auto limits = cfg["limits"].cast<std::vector<double>>();  // (lo, hi) of each arm joint
  // The drives (mm_pin/model/actuators.py, the same formula): effort, and a torque-speed line to the no-load speed.
  const auto clip_torque = cfg["clip_torque"].cast<bool>();
  const auto effort = cfg["effort"].cast<std::vector<double>>();
  const auto speed = cfg["speed"].cast<std::vector<double>>();
  const auto needs_kinematics = cfg["needs_kinematics"].cast<bool>();
  const auto needs_dynamics = cfg["needs_dynamics"].cast<bool>();
  const auto sensor_kind = cfg["sensors"].cast<int>();
  const auto callback_every = cfg["callback_every"].cast<std::int64_t>();
  const bool has_callback = !callback.is_none();
  const py::object refill = inputs["refill"].cast<py::object>();
  if (callback_every < 1) throw std::invalid_argument("callback_every must be >= 1");
  if (chunk < 1 || chunk % ratio != 0 || log_every < 1) throw std::invalid_argument("bad chunk or log_every");
  if (n_total < n_steps || (chunk < n_total && refill.is_none())) throw std::invalid_argument("inputs need a refill");
  if (static_cast<int>(effort.size()) != n || static_cast<int>(speed.size()) != n ||
      static_cast<int>(limits.size()) != 2 * (nq - 5))
    throw std::invalid_argument("effort and speed: one per actuator; limits: two per arm joint");
  const std::int64_t chunk_samples = chunk / ratio;
  const int n_plant = plant.n_signals();

  LawCall law;
  const py::array y_buf = law_buffers["y"].cast<py::array>(), mq_buf = law_buffers["mq"].cast<py::array>();
  const py::array ref_buf = law_buffers["ref"].cast<py::array>(), x_buf = law_buffers["x"].cast<py::array>();
  const py::array p_buf = law_buffers["p"].cast<py::array>();
  law.n_tau = n;
  law.n_x = x_buf.ndim() == 1 ? x_buf.shape(0) : -1;
  law.n_p = p_buf.ndim() == 1 ? p_buf.shape(0) : -1;
  law.n_sig = law_buffers["n_sig"].cast<std::int64_t>();
  if (law.n_x < 0 || law.n_p < 0 || law.n_sig < 0) throw std::invalid_argument("bad law buffers");
  double* Y = buffer_of(y_buf, y_size, "y");
  double* MQ = buffer_of(mq_buf, mq_size, "mq");
  double* REFB = buffer_of(ref_buf, ref_size, "ref");
  double* X = buffer_of(x_buf, law.n_x, "x");
  double* P = buffer_of(p_buf, law.n_p, "p");  // the law writes its workspace (after the parameters)
  const auto law_address = law_buffers["address"].cast<std::uintptr_t>();
  if (law_address != 0) {
    law.fn = reinterpret_cast<LawFn>(law_address);
  } else {
    law.step = law_buffers["step"].cast<py::object>();
    if (law.step.is_none()) throw std::invalid_argument("a law address or a Python step is needed");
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
    if (sensors.z_per_sample > 0) sensors.z = entry(inputs, "noise", chunk_samples, sensors.z_per_sample);
    sensors.size(n);
  } else if (sensor_kind != IDEAL) {
    throw std::invalid_argument("unknown sensor kind");
  }

  // When pending signals (Ctrl-C, SIGTERM) were last checked; see the loop.
  constexpr std::chrono::milliseconds SIGNAL_CHECK_PERIOD{50};
  auto signals_checked = std::chrono::steady_clock::now();
  bool slow_since_check = false;

  // Inputs of one chunk, indexed from its first step k0 (refill rewrites them in place).
  const double* R = entry(inputs, "ref", chunk_samples, ref_size);
  const double* Dm = entry(inputs, "d_mid", chunk, n);
  const double* De = entry(inputs, "d_end", chunk, n);
  const double* Dl = entry(inputs, "d_log", chunk + 1, n);
  // Logs: row k / log_every for every log_every-th step, and row n_log - 1 for the last step.
  double* TL = entry(logs, "t", n_log, 0);
  double* Q = entry(logs, "q", n_log, nq);
  double* NU = entry(logs, "nu", n_log, n);
  double* NUD = entry(logs, "nu_dot", n_log, n);
  double* TAU = entry(logs, "tau", n_log, n);
  double* TAUD = entry(logs, "tau_d", n_log, n);
  double* SIG = law.n_sig > 0 ? entry(logs, "sig", n_log, law.n_sig) : nullptr;
  double* XLOG = law.n_x > 0 ? entry(logs, "x", n_log, law.n_x) : nullptr;
  double* PLOG = n_plant > 0 ? entry(logs, "plant", n_log, n_plant) : nullptr;
  double* TAU_OUT = entry(logs, "bad_tau", n, 0);
  double* LAST_STATE = entry(logs, "last_state", nq + n, 0);  // (q, nu) of the step reached
  double* LAST_SIG = law.n_sig > 0 ? entry(logs, "last_sig", law.n_sig, 0) : nullptr;  // signals held last
  const RowArray q0 = cfg["q0"].cast<RowArray>();
  const RowArray nu0 = cfg["nu0"].cast<RowArray>();
  if (q0.size() != nq || nu0.size() != n) throw std::invalid_argument("bad initial state");

  std::fill(LAST_STATE, LAST_STATE + nq + n, 0.0);
  std::fill(MQ, MQ + mq_size, std::numeric_limits<double>::quiet_NaN());

  int status = COMPLETED;
  std::int64_t stop = n_steps - 1;
  Vec out_tau = Vec::Zero(n);
  {
    py::gil_scoped_release release;
    Vec tau = Vec::Zero(n), tau_d = Eigen::Map<const Vec>(Dl, n), total(n), a_log = Vec::Zero(n);
    Vec a_meas(n), tau_meas(n), new_tau(n), nu_c(n);
    Vec q_c = Vec::Zero(ctrl.model.nq);
    total = tau + tau_d;
    plant.start(q0.data(), Eigen::Map<const Vec>(nu0.data(), n), total, h);
    std::vector<double> x_next(static_cast<std::size_t>(law.n_x), 0.0), signals(static_cast<std::size_t>(law.n_sig), 0.0);
    Vec p(n_task), Jdot_nu(n_task), hc(n);
    Mat J(n_task, n), Mc(n, n);
    std::int64_t k0 = 0;  // first step of the current input chunk
    for (std::int64_t k = 0; k < n_steps; ++k) {
      if (k > 0 && k % chunk == 0) {
        py::gil_scoped_acquire acquire;
        n_steps = std::min(n_steps, refill(k).cast<std::int64_t>());
        k0 = k;
      }
      const double t_k = static_cast<double>(k) * h;  // = numpy.arange(n) * dt, the Python loop's times
      const std::int64_t row = k % log_every == 0 ? k / log_every : (k == n_total - 1 ? n_log - 1 : -1);
      const std::vector<double>& phys = plant.configuration();
      const Vec& nu = plant.velocity();
      std::copy(phys.begin(), phys.end(), LAST_STATE);
      for (int i = 0; i < n; ++i) LAST_STATE[nq + i] = nu(i);
      if (row >= 0) {
        TL[row] = t_k;
        std::copy(phys.begin(), phys.end(), Q + row * nq);
        for (int i = 0; i < n; ++i) NU[row * n + i] = nu(i);
      }
      bool out = (nu.array().abs() > nu_max).any();
      if (check_limits)
        for (int j = 0; j < nq - 5; ++j)
          if (!(limits[2 * j] <= phys[5 + j] && phys[5 + j] <= limits[2 * j + 1])) out = true;
      if (out) {
        status = BOUND;
        stop = k;
        break;
      }
      if (has_callback && k % callback_every == 0) {
        py::gil_scoped_acquire acquire;
        OutArray q_copy(nq), nu_copy(n);
        std::copy(LAST_STATE, LAST_STATE + nq, q_copy.mutable_data());
        std::copy(LAST_STATE + nq, LAST_STATE + nq + n, nu_copy.mutable_data());
        callback(t_k, q_copy, nu_copy);
      }
      if ((k & 4095) == 4095 || slow_since_check) {
        slow_since_check = false;
        signals_checked = std::chrono::steady_clock::now();
        py::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      }
      if (k % ratio == 0) {
        const std::int64_t s = (k - k0) / ratio;  // the sample's row in this chunk's inputs
        // What the law reads: the measurement, its model quantities and the reference sample.
        if (sensor_kind == ACTUATOR) {
          sensors.measure(s, phys, tau, plant.measured_acceleration(), tau_meas, a_meas);
        } else {
          tau_meas = tau;
          a_meas = plant.measured_acceleration();
        }
        std::copy(phys.begin(), phys.end(), Y);
        for (int i = 0; i < n; ++i) {
          Y[nq + i] = nu(i);
          Y[nq + n + i] = a_meas(i);
          Y[nq + 2 * n + i] = tau_meas(i);
        }
        if (needs_kinematics || needs_dynamics) {
          ctrl.to_pin(phys.data(), q_c);
          nu_c = nu;
          if (needs_kinematics) {
            ctrl.task_kinematics(q_c, nu_c, phys.data(), p, J, Jdot_nu);
            const int oJ = n_task, oA = n_task * (1 + n);
            for (int i = 0; i < n_task; ++i) {
              MQ[i] = p(i);
              MQ[oA + i] = Jdot_nu(i);
              for (int j = 0; j < n; ++j) MQ[oJ + i * n + j] = J(i, j);
            }
          }
          if (needs_dynamics) {
            ctrl.reduced_dynamics(q_c, nu_c, Mc, hc);
            const int oM = n_task * (2 + n), oH = oM + n * n;
            for (int i = 0; i < n; ++i) {
              MQ[oH + i] = hc(i);
              for (int j = 0; j < n; ++j) MQ[oM + i * n + j] = Mc(i, j);
            }
          }
        }
        std::copy(R + s * ref_size, R + (s + 1) * ref_size, REFB);
        // The law (its outputs start as NaN: a compiled step that raised leaves them so).
        new_tau.setConstant(std::numeric_limits<double>::quiet_NaN());
        const int law_status = law.call(t_k, Y, MQ, REFB, X, P, new_tau.data(), x_next.data(), signals.data());
        // A slow law (milliseconds a sample) would leave Ctrl-C unread for 4096 of its samples: the clock,
        // read once per sample (about 20 ns), asks for the check at the next step once 50 ms have passed.
        slow_since_check = std::chrono::steady_clock::now() - signals_checked > SIGNAL_CHECK_PERIOD;
        if (law_status != COMPLETED) {
          status = law_status;
          stop = k;
          break;
        }
        if (!new_tau.allFinite()) {
          status = TAU_NOT_FINITE;
          stop = k;
          out_tau = new_tau;
          break;
        }
        if (clip_torque) {
          for (int i = 0; i < n; ++i) {
            const double w = nu(i) / speed[i];
            const double hi = effort[i] * std::min(1.0, std::max(-1.0, 1.0 - w));
            const double lo = -effort[i] * std::min(1.0, std::max(-1.0, 1.0 + w));
            new_tau(i) = std::min(std::max(new_tau(i), lo), hi);
          }
        }
        std::copy(x_next.begin(), x_next.end(), X);
        plant.command(tau, new_tau);
        tau = new_tau;
      }
      const bool last = k == n_steps - 1;
      plant.advance(tau, tau_d, Dm + (k - k0) * n, De + (k - k0) * n, last, a_log);
      if (row >= 0) {
        for (int i = 0; i < n; ++i) {
          TAU[row * n + i] = tau(i);
          TAUD[row * n + i] = tau_d(i);
          NUD[row * n + i] = a_log(i);
        }
        for (std::int64_t i = 0; i < law.n_sig; ++i) SIG[row * law.n_sig + i] = signals[i];
        for (std::int64_t i = 0; i < law.n_x; ++i) XLOG[row * law.n_x + i] = X[i];
        if (n_plant > 0) plant.signals(PLOG + row * n_plant);
      }
      for (std::int64_t i = 0; i < law.n_sig; ++i) LAST_SIG[i] = signals[i];
      if (last) break;
      tau_d = Eigen::Map<const Vec>(Dl + (k + 1 - k0) * n, n);
      if (!plant.finite()) {
        status = STATE_NOT_FINITE;
        stop = k;
        break;
      }
      total = tau + tau_d;
      plant.settle(total);
    }
  }
  for (int i = 0; i < n; ++i) TAU_OUT[i] = out_tau(i);
  return py::make_tuple(status, stop);
}

// M (nv, nv, symmetric), nle (nv,) of a RobotModel at Pinocchio's (q, v): for the tests against Python's Pinocchio.
py::tuple crba_nle(RobotModel& km, const RowArray& q, const RowArray& v) {
  if (q.size() != km.model.nq || v.size() != km.nv) throw std::invalid_argument("q must be (nq_pin,) and v (nv,)");
  const Vec qq = Eigen::Map<const Vec>(q.data(), km.model.nq);
  const Vec vv = Eigen::Map<const Vec>(v.data(), km.nv);
  const Mat& Mq = km.mass_matrix(qq);
  OutArray Mo({km.nv, km.nv});
  for (int i = 0; i < km.nv; ++i)
    for (int j = 0; j < km.nv; ++j) Mo.mutable_at(i, j) = Mq(i, j);
  const Vec& h = km.nonlinear_effects(qq, vv);
  OutArray ho(km.nv);
  for (int i = 0; i < km.nv; ++i) ho.mutable_at(i) = h(i);
  return py::make_tuple(Mo, ho);
}

// Task position, J (n_task, n) and J_dot nu (n_task,) at physical q (nq,) and nu (n,): for the tests.
py::tuple task_kinematics(RobotModel& km, const RowArray& q, const RowArray& nu) {
  if (q.size() != km.nq || nu.size() != km.n) throw std::invalid_argument("q must be (nq,) and nu (n,)");
  Vec q_pin = Vec::Zero(km.model.nq), p(km.n_task), Jdot_nu(km.n_task);
  Mat J(km.n_task, km.n);
  km.to_pin(q.data(), q_pin);
  km.task_kinematics(q_pin, Eigen::Map<const Vec>(nu.data(), km.n), q.data(), p, J, Jdot_nu);
  OutArray po(km.n_task), Jo({km.n_task, km.n}), ao(km.n_task);
  for (int i = 0; i < km.n_task; ++i) {
    po.mutable_at(i) = p(i);
    ao.mutable_at(i) = Jdot_nu(i);
    for (int j = 0; j < km.n; ++j) Jo.mutable_at(i, j) = J(i, j);
  }
  return py::make_tuple(po, Jo, ao);
}

// RobotModel::task_position of every row of the physical configurations Q (N, nq): (N, n_task).
OutArray task_positions(RobotModel& km, const RowArray& Q) {
  if (Q.ndim() != 2 || Q.shape(1) != km.nq) throw std::invalid_argument("Q must be (N, nq)");
  const py::ssize_t rows = Q.shape(0);
  OutArray out({rows, static_cast<py::ssize_t>(km.n_task)});
  Vec q_pin = Vec::Zero(km.model.nq), p(km.n_task);
  const double* q = Q.data();
  double* o = out.mutable_data();
  for (py::ssize_t k = 0; k < rows; ++k, q += km.nq, o += km.n_task) {
    km.to_pin(q, q_pin);
    km.task_position(q_pin, q, p);
    std::copy(p.data(), p.data() + km.n_task, o);
  }
  return out;
}

// The floor of bench/bench_closed_loop.py called from C++: mean wall time in [s] of `calls`
// repetitions of 4 x (crba + nonLinearEffects) + the task kinematics' Pinocchio calls at
// Pinocchio's (q, v). Pinocchio's own work per closed-loop step, without any call overhead.
double floor_step_seconds(RobotModel& km, const RowArray& q, const RowArray& v, int calls) {
  if (q.size() != km.model.nq || v.size() != km.nv || calls < 1)
    throw std::invalid_argument("q (nq_pin,), v (nv,), calls >= 1");
  const Vec qq = Eigen::Map<const Vec>(q.data(), km.model.nq);
  const Vec vv = Eigen::Map<const Vec>(v.data(), km.nv);
  std::vector<pin::FrameIndex> fids;
  for (const auto& r : km.frames) fids.push_back(r.fid);
  py::gil_scoped_release release;
  return mm_pin_loop::floor_seconds(km.model, km.data, qq, vv, fids, calls);
}

}  // namespace

PYBIND11_MODULE(_closed_loop, m) {
  m.doc() = "mm_pin's closed loop (any plant, any law of the law protocol, sensors, logs) on Pinocchio's C++ algorithms";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  py::class_<RobotModel, std::shared_ptr<RobotModel>>(m, "RobotModel")
      .def(py::init<const std::vector<py::tuple>&, const RowArray&, const RowArray&, const std::vector<py::tuple>&,
                    const RowArray&, const std::vector<Slot>&, const std::vector<Slot>&, const std::vector<int>&, int,
                    const std::vector<std::array<int, 4>>&, int, const std::vector<std::array<int, 3>>&,
                    const RowArray&, bool>(),
           py::arg("joints"), py::arg("armature"), py::arg("gravity"), py::arg("task_frames"), py::arg("S_pin"),
           py::arg("linear"), py::arg("angles"), py::arg("v_perm"), py::arg("n_task"), py::arg("frame_rows"),
           py::arg("heading"), py::arg("posture"), py::arg("heading_row"), py::arg("fixed_sizes") = true)
      .def_readonly("nq", &RobotModel::nq)
      .def_readonly("nv", &RobotModel::nv)
      .def_readonly("n", &RobotModel::n)
      .def_readonly("n_task", &RobotModel::n_task)
      .def_readonly("fixed_sizes", &RobotModel::fixed_sizes);
  py::class_<Plant>(m, "Plant").def_property_readonly("n_signals", &Plant::n_signals);
  py::class_<RollingPlant, Plant>(m, "RollingPlant")
      .def(py::init<std::shared_ptr<RobotModel>>(), py::arg("model"))
      .def(py::init<std::shared_ptr<RobotModel>, const std::vector<py::tuple>&, const RowArray&, const RowArray&,
                    const RowArray&, const RowArray&, const RowArray&, const std::vector<int>&, const std::vector<int>&,
                    const std::vector<bool>&, double>(),
           py::arg("model"), py::arg("ff_joints"), py::arg("ff_armature"), py::arg("ff_gravity"), py::arg("A_pin"),
           py::arg("B_pin"), py::arg("distribute"), py::arg("ff_iq"), py::arg("ff_iv"), py::arg("ff_angle"),
           py::arg("r"));
  py::class_<SlipPlant, Plant>(m, "SlipPlant")
      .def(py::init<std::shared_ptr<RobotModel>, const std::vector<py::tuple>&, const RowArray&, const RowArray&,
                    const RowArray&, const RowArray&, const RowArray&, const std::vector<int>&, const std::vector<int>&,
                    const std::vector<bool>&, double, double, double>(),
           py::arg("model"), py::arg("ff_joints"), py::arg("ff_armature"), py::arg("ff_gravity"), py::arg("A_pin"),
           py::arg("B_pin"), py::arg("distribute"), py::arg("ff_iq"), py::arg("ff_iv"), py::arg("ff_angle"),
           py::arg("r"), py::arg("mu"), py::arg("stiffness"))
      .def_property_readonly("contacts", &SlipPlant::contacts);
  m.def("crba_nle", &crba_nle, py::arg("model"), py::arg("q"), py::arg("v"));
  m.def("task_kinematics", &task_kinematics, py::arg("model"), py::arg("q"), py::arg("nu"));
  m.def("task_positions", &task_positions, py::arg("model"), py::arg("Q"));
  m.def("floor_step_seconds", &floor_step_seconds, py::arg("model"), py::arg("q"), py::arg("v"), py::arg("calls"));
  m.def("run_loop", &run_loop, py::arg("plant"), py::arg("law_model"), py::arg("config"), py::arg("law"),
        py::arg("inputs"), py::arg("logs"), py::arg("callback"));
}
