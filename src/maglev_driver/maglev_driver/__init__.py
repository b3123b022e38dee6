"""Hardware driver nodes for the maglev rig."""
