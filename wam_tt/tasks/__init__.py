"""Tasks beyond table tennis on the same world, robot and primitives: Ball-Paddling (`paddle`)."""
