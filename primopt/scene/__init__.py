"""Scenes of obstacles and the arm's body in them: the scene file, the distances, the capsules.

``load_scene`` reads a scene file (:mod:`primopt.scene.scene`), ``capsule_obstacle`` and
``capsule_capsule`` are the closed-form distances (:mod:`primopt.scene.distance`),
``ArmBodies`` the arm's capsules and their kinematics (:mod:`primopt.scene.bodies`).
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__, __all__ = lazy_names(
    __name__,
    """
    scene: Scene Obstacle load_scene
    distance: Contact capsule_obstacle capsule_capsule
    bodies: ArmBodies LinkCapsule disabled_pairs
    """,
)
