"""The robot layer: the JACO2 j2n6s300 arm from its URDF (parsed once, in ``arm``).

``arm``: kinematics (FK, Jacobian, batched IK), joint limits, the URDF's geometry;
``world``: the PyBullet collision world (one per process, made lazily); ``hand`` and
``spheres``: numpy box and sphere models of the hand and links for the estimator.
Imports the scene layer only. This ``__init__`` imports nothing, so that the estimator
can use ``arm``, ``hand`` and ``spheres`` without loading PyBullet.
"""
