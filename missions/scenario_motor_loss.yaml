# A rotor lost in a hover over the maze start, with light wind. Run:
#   veg sim --scenario missions/scenario_motor_loss.yaml --speed max
world: maze
seed: 3
mocap: true
wind_m_s: 1.0
duration_s: 30
faults:
  - motor=2,at=15,thrust=0
