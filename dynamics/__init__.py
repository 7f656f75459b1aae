"""skyscale's model: an arm under a UAV, exactly, from its URDF."""
