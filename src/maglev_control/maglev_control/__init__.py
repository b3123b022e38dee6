"""Controllers for the maglev rig."""
