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

template <typename _Scalar, int _Options>
struct LoopJointsTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;

  typedef boost::variant<
      pinocchio::JointModelRevoluteTpl<Scalar, Options, 0>, pinocchio::JointModelRevoluteTpl<Scalar, Options, 1>,
      pinocchio::JointModelRevoluteTpl<Scalar, Options, 2>, pinocchio::JointModelFreeFlyerTpl<Scalar, Options>,
      pinocchio::JointModelPlanarTpl<Scalar, Options>, pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options>,
      pinocchio::JointModelPrismaticTpl<Scalar, Options, 0>, pinocchio::JointModelPrismaticTpl<Scalar, Options, 1>,
      pinocchio::JointModelPrismaticTpl<Scalar, Options, 2>,
      pinocchio::JointModelPrismaticUnalignedTpl<Scalar, Options>,
      pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 0>,
      pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 1>,
      pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 2>,
      pinocchio::JointModelRevoluteUnboundedUnalignedTpl<Scalar, Options>,
      boost::recursive_wrapper<pinocchio::JointModelMimicTpl<Scalar, Options, LoopJointsTpl>>>
      JointModelVariant;

  typedef boost::variant<
      pinocchio::JointDataRevoluteTpl<Scalar, Options, 0>, pinocchio::JointDataRevoluteTpl<Scalar, Options, 1>,
      pinocchio::JointDataRevoluteTpl<Scalar, Options, 2>, pinocchio::JointDataFreeFlyerTpl<Scalar, Options>,
      pinocchio::JointDataPlanarTpl<Scalar, Options>, pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options>,
      pinocchio::JointDataPrismaticTpl<Scalar, Options, 0>, pinocchio::JointDataPrismaticTpl<Scalar, Options, 1>,
      pinocchio::JointDataPrismaticTpl<Scalar, Options, 2>, pinocchio::JointDataPrismaticUnalignedTpl<Scalar, Options>,
      pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 0>,
      pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 1>,
      pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 2>,
      pinocchio::JointDataRevoluteUnboundedUnalignedTpl<Scalar, Options>,
      boost::recursive_wrapper<pinocchio::JointDataMimicTpl<Scalar, Options, LoopJointsTpl>>>
      JointDataVariant;
};

using Model = pinocchio::ModelTpl<double, 0, LoopJointsTpl>;
using Data = pinocchio::DataTpl<double, 0, LoopJointsTpl>;
using JointModel = pinocchio::JointModelTpl<double, 0, LoopJointsTpl>;

}  // namespace mm_pin_loop
