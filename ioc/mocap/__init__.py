"""From a c3d to a Reference: reading, scaling, inverse kinematics, filtering, phases, inverse dynamics."""
