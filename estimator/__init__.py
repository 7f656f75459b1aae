"""skyscale's estimators of payload mass and centre of mass."""
