# The demo's mission in the open field (30 x 30 m, no walls; people, cars, backpacks and
# phones on tables anywhere in 4..26 m): an S over the field, 2 m up, every waypoint outside
# the area where objects stand (the legs cross it: the planner goes round what it finds),
# landing on pad3.
name: field survey
world: {name: field, seed: 0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
takeoff_alt_m: 2.0
speed_m_s: 1.5
waypoints:
  - {n: 2.0, e: 2.0, d: -2.0, name: start}
  - {n: 27.0, e: 3.0, d: -2.0, name: north-west}
  - {n: 27.0, e: 15.0, d: -2.0, name: north middle}
  - {n: 3.0, e: 15.0, d: -2.0, name: south middle}
  - {n: 3.0, e: 27.0, d: -2.0, name: south-east}
  - {n: 27.0, e: 27.0, d: -2.0, name: north-east}
  - {n: 15.0, e: 27.0, d: -2.0, name: pad3}
landing_zones:
  - {name: pad3, n: 15.0, e: 27.0, radius_m: 0.5}
  - {name: pad1, n: 3.0, e: 3.0, radius_m: 0.5}
  - {name: pad2, n: 27.0, e: 5.0, radius_m: 0.5}
surveillance: {classes: [person, car, backpack, cell phone], watch_list: [], min_confidence: 0.5}
failsafe: {link_loss: hold_then_land, battery_low: land, motor_loss: best_zone}
