# The demo's mission: survey the maze from its start cell along the first corridor.
name: maze survey
world: {name: maze, seed: 0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
takeoff_alt_m: 1.2
speed_m_s: 0.8
waypoints:
  - {n: 0.75, e: 0.75, d: -1.2, name: start}
  - {n: 0.75, e: 0.75, d: -1.2, hold_s: 2, name: look around}
landing_zones:
  - {name: home, n: 0.75, e: 0.75, radius_m: 0.5}
surveillance: {classes: [person, car, backpack, cell phone], watch_list: [], min_confidence: 0.5}
failsafe: {link_loss: hold_then_land, battery_low: land, motor_loss: best_zone}
