"""Launch file, parameter file, Fast DDS profile and scenarios of the maglev stack (data), and
how the stack's processes are configured (``environment``)."""
