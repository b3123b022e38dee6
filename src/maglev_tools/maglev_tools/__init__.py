"""The ``maglev`` command: verbs for the stack without a ROS install (process management,
introspection, bags, plots, the demo)."""
