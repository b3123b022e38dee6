# maglev stack parameters (ROS 2 parameter file).
# Loaded by the bringup launch files; installed to share/maglev_bringup/config.
# Parameters are added here as the nodes gain them.
/**:
  ros__parameters: {}
