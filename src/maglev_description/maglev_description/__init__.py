"""Physical parameters and model description of the maglev rig."""
