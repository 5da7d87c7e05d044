// The joint collection of the compiled loop: the fourteen joint kinds that `joint_from`
// (pinocchio_calls.cpp) builds from mm_pin's models, instead of Pinocchio's default collection of 25.
// Every algorithm the loop calls instantiates its joint visitors once per alternative of the
// variant: with fewer alternatives the extension builds in half the time (.notes/native.md), with
// the same joint types and the same algorithms, so the same arithmetic. The mimic joint stays, as
// a recursive alternative, because Pinocchio's ModelTpl::addJoint and DataTpl ask every collection
// for it (boost::get<JointModelMimicTpl>); the loop never builds one.
#pragma once

#include "pinocchio/multibody.hpp"

namespace mm_pin_loop {

// The joint data of a joint model, through Pinocchio's traits (model -> joint -> data).
template <class JointModel>
using JointDataOf = typename pinocchio::traits<typename pinocchio::traits<JointModel>::JointDerived>::JointDataDerived;

// One variant of joint models and the matching one of joint data, from one list of kinds, the mimic joint
// appended to both as a recursive alternative.
template <class MimicModel, class MimicData, class... Joints>
struct JointVariants {
  typedef boost::variant<Joints..., boost::recursive_wrapper<MimicModel>> JointModelVariant;
  typedef boost::variant<JointDataOf<Joints>..., boost::recursive_wrapper<MimicData>> JointDataVariant;
};

template <typename _Scalar, int _Options>
struct LoopJointsTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;

  typedef JointVariants<pinocchio::JointModelMimicTpl<Scalar, Options, LoopJointsTpl>,
                        pinocchio::JointDataMimicTpl<Scalar, Options, LoopJointsTpl>,
                        pinocchio::JointModelRevoluteTpl<Scalar, Options, 0>,
                        pinocchio::JointModelRevoluteTpl<Scalar, Options, 1>,
                        pinocchio::JointModelRevoluteTpl<Scalar, Options, 2>,
                        pinocchio::JointModelFreeFlyerTpl<Scalar, Options>,
                        pinocchio::JointModelPlanarTpl<Scalar, Options>,
                        pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options>,
                        pinocchio::JointModelPrismaticTpl<Scalar, Options, 0>,
                        pinocchio::JointModelPrismaticTpl<Scalar, Options, 1>,
                        pinocchio::JointModelPrismaticTpl<Scalar, Options, 2>,
                        pinocchio::JointModelPrismaticUnalignedTpl<Scalar, Options>,
                        pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 0>,
                        pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 1>,
                        pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 2>,
                        pinocchio::JointModelRevoluteUnboundedUnalignedTpl<Scalar, Options>>
      Kinds;
  typedef typename Kinds::JointModelVariant JointModelVariant;
  typedef typename Kinds::JointDataVariant JointDataVariant;
};

using Model = pinocchio::ModelTpl<double, 0, LoopJointsTpl>;
using Data = pinocchio::DataTpl<double, 0, LoopJointsTpl>;
using JointModel = pinocchio::JointModelTpl<double, 0, LoopJointsTpl>;

}  // namespace mm_pin_loop
