# two_walls with the gap north-west of the first wall and the gap south-east of the second shut
# in attempt 1 only: attempt 1 has to zig-zag round the other ends (13.34 m at best), and from
# attempt 2 on either straight way is open again (12.12 m), for the attempts to learn.
name: two_walls_shortcut
bounds: [0.0, 0.0, 10.0, 9.5]      # xmin, ymin, xmax, ymax [m]; outer walls on the border
wall_thickness: 0.1                # [m]
walls:                             # segments x1, y1, x2, y2 [m]
  - [8.00, 4.77, 5.54, 7.67]       # 2.6 m from the start, 3.8 m long
  - [2.95, 0.76, 0.75, 3.36]       # 1.1 m from the goal, 3.4 m long
robot: {radius: 0.2}               # [m]
start: [8.75, 7.9, 42.0]           # x [m], y [m], yaw [deg]
goal: [1.01, 1.35]                 # x [m], y [m]
sensor: {range: 1.5, fov_deg: 360, beams: 360}
attempt_walls:                     # x1, y1, x2, y2 [m]; attempts counted from 1
  - {wall: [5.54, 7.67, 4.9, 9.45], until_attempt: 1}
  - {wall: [2.95, 0.76, 3.6, 0.05], until_attempt: 1}
