// The Pinocchio calls of the compiled loop, instantiated on its joint collection (pinocchio_calls.hpp).
#include "pinocchio_calls.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/joint-configuration.hpp"
#include "pinocchio/algorithm/kinematics.hpp"
#include "pinocchio/algorithm/rnea.hpp"

namespace pin = pinocchio;

namespace mm_pin_loop {

namespace {

// One of the kinds of the loop's joint collection (loop_joints.hpp): a kind added here goes there too.
JointModel joint_from(const std::string& kind, const Eigen::Vector3d& axis) {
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
  if (kind == "JointModelPX") return pin::JointModelPX();
  if (kind == "JointModelPY") return pin::JointModelPY();
  if (kind == "JointModelPZ") return pin::JointModelPZ();
  if (kind == "JointModelPrismaticUnaligned") return pin::JointModelPrismaticUnaligned(axis);
  throw std::invalid_argument("joint type " + kind + " is not supported by the compiled loop");
}

}  // namespace

pin::JointIndex add_joint(Model& model, pin::JointIndex parent, const std::string& kind, const Eigen::Vector3d& axis,
                          const pin::SE3& placement, const std::string& name) {
  return model.addJoint(parent, joint_from(kind, axis), placement, name);
}

pin::FrameIndex add_frame(Model& model, const std::string& name, pin::JointIndex parent, const pin::SE3& placement) {
  return model.addFrame(pin::Frame(name, parent, placement, pin::OP_FRAME), false);
}

void make_data(const Model& model, Data& data) { data = Data(model); }

void crba(const Model& model, Data& data, const Vec& q) { pin::crba(model, data, q, pin::Convention::LOCAL); }

const Vec& nonlinear_effects(const Model& model, Data& data, const Vec& q, const Vec& v) {
  return pin::nonLinearEffects(model, data, q, v);
}

const Vec& rnea(const Model& model, Data& data, const Vec& q, const Vec& v, const Vec& a) {
  return pin::rnea(model, data, q, v, a);
}

void integrate(const Model& model, const Vec& q, const Vec& v, Vec& out) { pin::integrate(model, q, v, out); }

void motion_and_jacobians(const Model& model, Data& data, const Vec& q, const Vec& v, const Vec& a) {
  pin::forwardKinematics(model, data, q, v, a);
  pin::computeJointJacobians(model, data);
}

void placements(const Model& model, Data& data, const Vec& q) { pin::forwardKinematics(model, data, q); }

void frame_jacobian(const Model& model, Data& data, pin::FrameIndex frame, Mat& J) {
  pin::getFrameJacobian(model, data, frame, pin::LOCAL_WORLD_ALIGNED, J);
}

Eigen::Vector3d frame_classical_acceleration(const Model& model, Data& data, pin::FrameIndex frame) {
  // A copy: linear() of the returned temporary would dangle.
  return pin::getFrameClassicalAcceleration(model, data, frame, pin::LOCAL_WORLD_ALIGNED).linear();
}

Eigen::Vector3d frame_position(const Model& model, Data& data, pin::FrameIndex frame) {
  return pin::updateFramePlacement(model, data, frame).translation();
}

double floor_seconds(const Model& model, Data& data, const Vec& q, const Vec& v,
                     const std::vector<pin::FrameIndex>& frames, int calls) {
  const Vec zero = Vec::Zero(model.nv);
  Mat J6 = Mat::Zero(6, model.nv);
  double sink = 0.0;
  const auto start = std::chrono::steady_clock::now();
  for (int c = 0; c < calls; ++c) {
    for (int stage = 0; stage < 4; ++stage) {
      pin::crba(model, data, q, pin::Convention::LOCAL);
      pin::nonLinearEffects(model, data, q, v);
    }
    pin::forwardKinematics(model, data, q, v, zero);
    pin::computeJointJacobians(model, data, q);
    pin::updateFramePlacements(model, data);
    for (const auto fid : frames) {
      pin::getFrameJacobian(model, data, fid, pin::LOCAL_WORLD_ALIGNED, J6);
      sink += pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED).linear()(0);
      sink += J6(0, 0);
    }
    sink += data.M(0, 0) + data.nle(0);
  }
  const auto stop = std::chrono::steady_clock::now();
  if (!std::isfinite(sink)) throw std::runtime_error("non-finite floor computation");
  return std::chrono::duration<double>(stop - start).count() / calls;
}

}  // namespace mm_pin_loop
