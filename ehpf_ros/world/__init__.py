"""The world: world files and their geometry, planar frames, occupancy grids, seeded families."""
