"""skyscale co-simulation and command line."""
