# The demo's mission: through the seed-0 maze from the start cell to the far corner
# (corridor corners as waypoints; 15 m of corridor), land on the goal zone.
# The corners come from the maze's cell graph; the planner (issue 7) will find such paths itself.
name: maze survey
world: {name: maze, seed: 0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
takeoff_alt_m: 1.2
speed_m_s: 0.8
waypoints:
  - {n: 0.75, e: 0.75, d: -1.2, name: start}
  - {n: 0.75, e: 5.25, d: -1.2, name: first corner}
  - {n: 8.25, e: 5.25, d: -1.2, hold_s: 1, name: long corridor end}
  - {n: 8.25, e: 8.25, d: -1.2, name: goal}
landing_zones:
  - {name: goal, n: 8.25, e: 8.25, radius_m: 0.5}
  - {name: pad1, n: 3.75, e: 2.25, radius_m: 0.4}
  - {name: pad2, n: 0.75, e: 6.75, radius_m: 0.4}
  - {name: pad3, n: 3.75, e: 6.75, radius_m: 0.4}
surveillance: {classes: [person, car, backpack, cell phone], watch_list: [], min_confidence: 0.5}
failsafe: {link_loss: hold_then_land, battery_low: land, motor_loss: best_zone}
