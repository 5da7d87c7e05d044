// The Pinocchio algorithms the compiled loop calls, on its joint collection (loop_joints.hpp), declared
// here and compiled in their own translation unit (pinocchio_calls.cpp). Their template instantiations,
// the joint visitors of each algorithm for each joint kind, are most of the extension's build; in a unit
// of their own they compile beside the loop's, on another core (setup.py). Each is one Pinocchio call
// (or a fixed sequence of them), with the same arguments and the same arithmetic as when it was called
// in place.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "loop_joints.hpp"

namespace mm_pin_loop {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;

// model.addJoint(parent, joint of `kind` (a JointModel class name) about `axis`, placement, name).
pinocchio::JointIndex add_joint(Model& model, pinocchio::JointIndex parent, const std::string& kind,
                                const Eigen::Vector3d& axis, const pinocchio::SE3& placement,
                                const std::string& name);
// model.addFrame(an operational frame `name` on joint `parent` at `placement`), inertia not appended.
pinocchio::FrameIndex add_frame(Model& model, const std::string& name, pinocchio::JointIndex parent,
                                const pinocchio::SE3& placement);
// data = Data(model).
void make_data(const Model& model, Data& data);

// crba (LOCAL convention): data.M, its upper triangle.
void crba(const Model& model, Data& data, const Vec& q);
// nonLinearEffects: data.nle.
const Vec& nonlinear_effects(const Model& model, Data& data, const Vec& q, const Vec& v);
// rnea: the generalised forces.
const Vec& rnea(const Model& model, Data& data, const Vec& q, const Vec& v, const Vec& a);
// integrate(q, v) into out.
void integrate(const Model& model, const Vec& q, const Vec& v, Vec& out);

// forwardKinematics(q, v, a), then computeJointJacobians (at that kinematics).
void motion_and_jacobians(const Model& model, Data& data, const Vec& q, const Vec& v, const Vec& a);
// forwardKinematics(q) (placements only).
void placements(const Model& model, Data& data, const Vec& q);
// getFrameJacobian (LOCAL_WORLD_ALIGNED) into J (6, nv).
void frame_jacobian(const Model& model, Data& data, pinocchio::FrameIndex frame, Mat& J);
// getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED), its linear part.
Eigen::Vector3d frame_classical_acceleration(const Model& model, Data& data, pinocchio::FrameIndex frame);
// updateFramePlacement, its translation.
Eigen::Vector3d frame_position(const Model& model, Data& data, pinocchio::FrameIndex frame);

// The Pinocchio floor of one closed-loop step: the mean wall time in [s] of `calls` repetitions of
// 4 x (crba + nonLinearEffects), then forwardKinematics(q, v, 0), computeJointJacobians(q),
// updateFramePlacements and each task frame's Jacobian and classical acceleration (buffers allocated
// before the clock starts). Throws std::runtime_error if the results are not finite.
double floor_seconds(const Model& model, Data& data, const Vec& q, const Vec& v,
                     const std::vector<pinocchio::FrameIndex>& frames, int calls);

}  // namespace mm_pin_loop
