# The demo's mission in the hall (16 x 12 m, four pillars at n = 5, 11 m and e = 4, 8 m;
# people, backpacks and phones on tables anywhere in 1.5..14.5 x 1.5..10.5 m): up the west
# side, back down the aisle between the pillars, up the east side, landing on pad2.
name: hall survey
world: {name: hall, seed: 0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
takeoff_alt_m: 1.2
speed_m_s: 0.8
waypoints:
  - {n: 1.5, e: 1.5, d: -1.2, name: start}
  - {n: 14.5, e: 1.2, d: -1.2, name: north-west}
  - {n: 14.5, e: 6.0, d: -1.2, name: north aisle}
  - {n: 1.5, e: 6.0, d: -1.2, name: south aisle}
  - {n: 1.2, e: 10.8, d: -1.2, name: south-east}
  - {n: 14.0, e: 10.0, d: -1.2, name: pad2}
landing_zones:
  - {name: pad2, n: 14.0, e: 10.0, radius_m: 0.5}
  - {name: pad1, n: 2.0, e: 2.0, radius_m: 0.5}
surveillance: {classes: [person, car, backpack, cell phone], watch_list: [], min_confidence: 0.5}
failsafe: {link_loss: hold_then_land, battery_low: land, motor_loss: best_zone}
