# Benchmark scenario of issue #4: four rovers, lined up 6 m apart along the left side, cross a
# field of twelve obstacles to a shared goal in the upper right. Each rover has an obstacle on
# or near its straight line, others sit between the lanes, and the lanes converge at the goal,
# whose 3.5 m safe zone holds four vehicles 2.25 m apart. No obstacle covers a start (or a
# start moved 0.5 m ahead, the benchmark's warm replan) or the goal. Same vehicles and weights
# as the seed scenario (pure minimum time).
/**:
  ros__parameters:
    vehicles: [rover1, rover2, rover3, rover4]
    start: {x: [0.0, 0.0, 0.0, 0.0], y: [14.0, 8.0, 2.0, -4.0], yaw: [0.0, 0.0, 0.0, 0.0]}
    vehicle: {speed: 0.2, wheelbase: 2.0, max_steering: 1.5707963267948966}
    goal: {x: 26.0, y: 14.0, radius: 3.5}
    obstacles:
      x: [8.0, 6.0, 6.5, 6.0, 13.0, 13.0, 16.5, 17.0, 18.5, 10.0, 20.0, 12.0]
      y: [13.2, 9.0, 4.2, -0.5, 9.5, 6.5, 7.0, 14.6, 10.0, -4.0, 3.0, 18.0]
      radius: [1.5, 1.5, 1.5, 1.5, 1.2, 1.0, 1.5, 1.5, 1.4, 1.5, 1.5, 1.5]
    min_separation: 2.25
    separation_release_radius: 0.0
    obstacle_margin: 0.0
    collocation: {nodes: 65}
    weights: {time: 1.0, goal: 0.0, control: 0.0, penalty: 0.0}
    frame_id: map
    # simulator_node
    rate: 10.0
    time_scale: 1.0
