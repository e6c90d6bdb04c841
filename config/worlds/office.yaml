# An office floor from a map_server map (tools/office_map.py draws it): 400 x 400 cells at
# 0.05 m, eight rooms on a corridor. The map gives the walls and the bounds; two round posts
# stand in the rooms; start and goal lie in opposite rooms, 17.5 m apart as the crow flies.
name: office
map: maps/office.yaml              # map_server YAML, relative to this file
circles:                           # round posts x, y, radius [m]
  - [16.2, 13.0, 0.15]
  - [11.0, 14.0, 0.25]
robot: {radius: 0.2}               # [m]
start: [-0.975, 4.0, 0.0]          # x [m], y [m], yaw [deg]
goal: [16.5, 16.0]                 # x [m], y [m]
sensor: {range: 2.0, fov_deg: 360, beams: 360}
