"""Learning across attempts: the map the scans built, clearance, route evolution, memory."""
