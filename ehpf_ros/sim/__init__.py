"""The simulator's physics: the pymunk world, the disk robot, the lidar."""
