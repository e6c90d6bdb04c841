# house (the paper's second scenario) with one more door, between room_2 and room_3, and the
# door the first attempt takes from room_2 to the corridor shut from attempt 2 on: the learned
# route is blocked, and the next one goes through room_3 and its door to the corridor.
name: house_door_closes
bounds: [0.0, 0.0, 12.0, 8.0]      # xmin, ymin, xmax, ymax [m]
wall_thickness: 0.1                # [m]
walls:                             # segments x1, y1, x2, y2 [m]
  # north side of the corridor (y = 5), doors of room_2 and room_3
  - [0.0, 5.0, 5.6, 5.0]
  - [6.5, 5.0, 9.6, 5.0]           # room_2 door: x 5.6 .. 6.5
  - [10.5, 5.0, 12.0, 5.0]         # room_3 door: x 9.6 .. 10.5
  - [4.0, 5.0, 4.0, 6.0]           # room_1 | room_2, door: y 6.0 .. 6.9
  - [4.0, 6.9, 4.0, 8.0]
  - [8.0, 5.0, 8.0, 6.0]           # room_2 | room_3, door: y 6.0 .. 6.9 (not in house)
  - [8.0, 6.9, 8.0, 8.0]
  # south side of the corridor (y = 3.5), doors of kitchen, bathroom, living room
  - [0.0, 3.5, 4.1, 3.5]
  - [5.0, 3.5, 6.1, 3.5]           # kitchen door: x 4.1 .. 5.0
  - [7.0, 3.5, 8.6, 3.5]           # bathroom door: x 6.1 .. 7.0
  - [9.5, 3.5, 12.0, 3.5]          # living room door: x 8.6 .. 9.5
  - [5.0, 0.0, 5.0, 3.5]           # kitchen | bathroom
  - [8.0, 0.0, 8.0, 3.5]           # bathroom | living room
  # furniture: a kitchen counter and a table in room_1
  - [0.0, 1.8, 1.6, 1.8]
  - [1.8, 6.4, 2.6, 6.4]
robot: {radius: 0.2}               # [m]
start: [1.0, 7.2, -20.0]           # x [m], y [m], yaw [deg]
goal: [1.0, 0.8]                   # x [m], y [m]
sensor: {range: 3.0, fov_deg: 180, beams: 181}
rooms:
  - {name: room_1, rect: [0.0, 5.0, 4.0, 8.0]}
  - {name: room_2, rect: [4.0, 5.0, 8.0, 8.0]}
  - {name: room_3, rect: [8.0, 5.0, 12.0, 8.0]}
  - {name: corridor, rect: [0.0, 3.5, 12.0, 5.0]}
  - {name: kitchen, rect: [0.0, 0.0, 5.0, 3.5]}
  - {name: bathroom, rect: [5.0, 0.0, 8.0, 3.5]}
  - {name: living_room, rect: [8.0, 0.0, 12.0, 3.5]}
# From attempt 2 on, room_2's door to the corridor is shut: the way runs on through room_3.
attempt_walls:
  - {wall: [5.6, 5.0, 6.5, 5.0], from_attempt: 2}
