# The seed scenario in a world that departs from the planner's model (issue #12): the steering
# pulls 0.05 rad to one side with 0.05 rad of noise, the vehicles are 10 % slower than planned
# and the poses are measured with 2 cm / 0.005 rad of noise, all from one seed. A seventh
# obstacle (1 m radius) comes down across rover1's route at 0.1 m/s, and the rovers differ:
# rover2 is 10 % faster, has a 2.5 m wheelbase and steers at most 1.2 rad. Planned once and
# followed open loop, the fleet misses; replanned every second (wall clock) from the measured
# poses and the obstacle's live state, it arrives. The undisturbed original is
# seed_scenario.yaml.
#
# The seed paper's set-up (section III): two rovers, 2.25 m apart at least, V = 0.2 m/s,
# L = 2 m, steering up to +-pi/2, goal (25, 15) with a 2.5 m safe zone. The paper's figures
# are not in its text, so this obstacle field is ours (issue #2). Pure minimum time.
/**:
  ros__parameters:
    vehicles: [rover1, rover2]
    start: {x: [0.0, 0.0], y: [0.0, -4.0], yaw: [0.0, 0.0]}
    # one value for every vehicle, or one per vehicle
    vehicle: {speed: [0.2, 0.22], wheelbase: [2.0, 2.5], max_steering: [1.5707963267948966, 1.2]}
    goal: {x: 25.0, y: 15.0, radius: 2.5}
    obstacles:
      x: [12.5, 5.0, 7.0, 19.0, 17.5, 21.5, 12.0]
      y: [6.5, 4.0, -3.0, 9.5, 15.5, 3.5, 22.0]
      radius: [3.5, 2.0, 1.8, 2.0, 1.8, 2.0, 1.0]
      # [m/s]; x, y are where an obstacle is when the mission starts
      vx: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      vy: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.1]
    min_separation: 2.25
    separation_release_radius: 0.0
    obstacle_margin: 0.5
    collocation: {nodes: 65}
    weights: {time: 1.0, goal: 0.0, control: 0.0, penalty: 0.0}
    frame_id: map
    # planner_node: receding-horizon replanning [s, wall clock]
    replan_period: 1.0
    # simulator_node
    rate: 10.0
    time_scale: 5.0
    disturbance:
      seed: 7
      steering_bias: 0.05
      steering_noise: 0.05
      speed_scale_error: -0.1
      position_noise: 0.02
      yaw_noise: 0.005
