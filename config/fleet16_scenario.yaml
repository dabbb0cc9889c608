# Fleet benchmark of issue #11: sixteen rovers in two columns of eight (x = 0 and x = -3,
# y = 0 .. -21, 3 m apart), heading +x, cross the seed scenario's six obstacles to its goal
# (25, 15). The 7 m safe zone holds sixteen vehicles 2.25 m apart
# (collocation_planner.packing). Same vehicles and weights as the seed scenario.
/**:
  ros__parameters:
    vehicles: [rover1, rover2, rover3, rover4, rover5, rover6, rover7, rover8, rover9, rover10, rover11, rover12, rover13, rover14, rover15, rover16]
    start:
      x: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -3.0, -3.0, -3.0, -3.0, -3.0, -3.0, -3.0, -3.0]
      y: [0.0, -3.0, -6.0, -9.0, -12.0, -15.0, -18.0, -21.0, 0.0, -3.0, -6.0, -9.0, -12.0, -15.0, -18.0, -21.0]
      yaw: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    vehicle: {speed: 0.2, wheelbase: 2.0, max_steering: 1.5707963267948966}
    goal: {x: 25.0, y: 15.0, radius: 7.0}
    obstacles:
      x: [12.5, 5.0, 7.0, 19.0, 17.5, 21.5]
      y: [6.5, 4.0, -3.0, 9.5, 15.5, 3.5]
      radius: [3.5, 2.0, 1.8, 2.0, 1.8, 2.0]
    min_separation: 2.25
    separation_release_radius: 0.0
    obstacle_margin: 0.0
    collocation: {nodes: 65}
    weights: {time: 1.0, goal: 0.0, control: 0.0, penalty: 0.0}
    # A 16-vehicle cold plan takes minutes (164-313 s measured; README "Scaling"), over the
    # 120 s default.
    max_solve_time: 900.0
    frame_id: map
    # simulator_node
    rate: 10.0
    time_scale: 1.0
