"""Tasks beyond table tennis, each in a room of its own: they reuse the world, the robot, the primitives and the
episode's records (docs/design.md)."""
