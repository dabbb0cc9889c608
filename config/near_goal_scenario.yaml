# The paper's "different initial conditions" case: rover1 starts at (30, 15), 5 m beside
# the goal, rover2 at (0, -4). Both must arrive together, so rover1 has to spend the
# difference (loop away and back, or wait turning on the spot). Same obstacles as the seed.
/**:
  ros__parameters:
    vehicles: [rover1, rover2]
    start: {x: [30.0, 0.0], y: [15.0, -4.0], yaw: [0.0, 0.0]}
    vehicle: {speed: 0.2, wheelbase: 2.0, max_steering: 1.5707963267948966}
    goal: {x: 25.0, y: 15.0, radius: 2.5}
    obstacles:
      x: [12.5, 5.0, 7.0, 19.0, 17.5, 21.5]
      y: [6.5, 4.0, -3.0, 9.5, 15.5, 3.5]
      radius: [3.5, 2.0, 1.8, 2.0, 1.8, 2.0]
    min_separation: 2.25
    separation_release_radius: 0.0
    obstacle_margin: 0.0
    collocation: {nodes: 65}
    weights: {time: 1.0, goal: 0.0, control: 0.0, penalty: 0.0}
    frame_id: map
    # simulator_node
    rate: 10.0
    time_scale: 1.0
