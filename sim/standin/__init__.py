"""A stand-in ROS 2 robot: nav2's ``navigate_to_pose``, odometry and graph fragments over rmw_zenoh's format.

``cavex ros2-standin`` runs one (:mod:`sim.standin.run`, the robot itself :mod:`sim.standin.robot`). It is written from
rmw_zenoh's design description, independently of cavex's ``ros2`` body
(:mod:`rosbody`): its own interface reading, type hashes and CDR
(:mod:`sim.standin.idl`) and its own key expressions, liveliness tokens and
attachments (:mod:`sim.standin.wire`). It shares only the shipped definitions
(:mod:`rosdefs`).
"""

from sim.standin.idl import InterfaceError, Interfaces

__all__ = ["InterfaceError", "Interfaces"]
