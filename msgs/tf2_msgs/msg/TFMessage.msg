# A batch of transforms between coordinate frames: the message of /tf (moving frames) and /tf_static
# (fixed frames, published transient-local). Restated from the published tf2_msgs definition (ROS 2
# Jazzy); the fields must stay exactly these, so that the type (and its RIHS01 type hash) equals the
# one RViz, Foxglove and tf2 expect.
geometry_msgs/TransformStamped[] transforms
