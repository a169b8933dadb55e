"""Tasks beyond table tennis, each in a room of its own: Ball-Paddling (`paddle`) and Ball-in-a-Cup (`cup`).
They reuse the world, the robot, the primitives and the episode's records (docs/design.md)."""
