"""The first attempt: local problem, projected point (eq. 5/6), segment, control, navigator."""
