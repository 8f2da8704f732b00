"""The machine as ROS tools draw it, without ROS: the kinematic tree of links and joints from the machine
YAML (:mod:`~ehm.description.tree`), its URDF (:mod:`~ehm.description.urdf`), joint states and the
transforms of /tf and /tf_static (:class:`~ehm.description.tree.MachineTree`), and marker descriptions
(:mod:`~ehm.description.markers`) a node converts to visualization_msgs. Frame and joint names:
:mod:`~ehm.description.names`.
"""
