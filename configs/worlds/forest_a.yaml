# forest_a (after Fig. 2a of the SCP-MPPI paper): scattered 0.75 m trunks, no trap.
# Generated once by sim_bridge.forest.random_forest and frozen here; start/goal 18 m apart.
name: forest_a
cylinders:              # [north_m, east_m, radius_m]
  - [10.751, 5.561, 0.75]
  - [12.86, -3.847, 0.75]
  - [6.202, 5.23, 0.75]
  - [2.074, 4.497, 0.75]
  - [13.159, -0.449, 0.75]
  - [6.242, -3.102, 0.75]
  - [5.568, -0.769, 0.75]
  - [9.064, 0.749, 0.75]
  - [15.937, 4.097, 0.75]
  - [10.576, -6.385, 0.75]
  - [2.5, 0.208, 0.75]
  - [8.956, -3.535, 0.75]
  - [2.165, -4.306, 0.75]
  - [7.174, -6.948, 0.75]
  - [15.702, 1.26, 0.75]
  - [15.55, -3.99, 0.75]
  - [11.471, 3.039, 0.75]
  - [4.841, -6.29, 0.75]
start: [0.0, 0.0, 1.5]   # [north_m, east_m, altitude_m], altitude positive up
goal: [18.0, 0.0, 1.5]
