# Parameters of the ros2_tire_ride node suite (all three nodes and the offline
# tire-ride command read this one file).  Same schema as config/thesis.yaml;
# the tire has a realistic tread-band damping here (tire.eta), the thesis has none.
/**:
  ros__parameters:
    speed: 19.2              # m/s (omega_bar = 60 rad/s)
    road:
      model: thesis          # smooth road of eq. (6.16)
      seed: 1
      sample_rate: 1000.0    # Hz
      length: 20000.0        # m before the synthesized road repeats
      n_min: 0.01            # cycle/m, lowest spatial frequency synthesized
      n_max: 10.0            # cycle/m, highest
      events: ""             # e.g. "bump@200:0.05:0.5,pothole@400:-0.04:0.8" (kind@position:height:length, m)
      profile_csv: ""        # measured profile replacing the synthesized road (docs/road_profile_csv.md)
      profile_mode: stop     # at the end of a measured profile: stop (hold) or loop
      profile_interpolation: spline
    tire:
      a: 0.32                # m
      b: 0.16                # m
      h: 0.008               # m
      rho: 1200.0            # kg/m^3
      E: 4.9e+8              # Pa
      p: 206910.0            # Pa
      eta: 1.2e-4            # s, tread-band damping (about 3 % at 80 Hz)
    vehicle:
      m_s: 200.0             # kg
      m_w: 30.0              # kg
      k: 18000.0             # N/m
      c: 1600.0              # N s/m
    model:
      harmonics: 10
      max_frequency: 6000.0  # rad/s
      integration_rate: 2000.0
      publish_rate: 200.0
      speed_tolerance: 0.1   # m/s: a speed change beyond this rebuilds the model
      max_gap: 1.0           # s: a longer hole in the road stream restarts the integration
    spectral:
      window: 30.0
      averaging: sliding
      report_rate: 1.0
      spectrum_rate: 0.2
      segment_length: 8192   # samples at model.integration_rate (4.1 s, 0.24 Hz resolution)
    roughness:
      segment_length: 100.0  # m: road/roughness (IRI, ISO 8608 class) per 100 m of road/profile
    sensors:                 # simulated by hybrid_model_node (model/sensors.py; ADXL313 accelerometer defaults)
      imu: true              # imu/data: body IMU (sensor_msgs/Imu, frame imu_link, z up, with gravity)
      hub: false             # hub/imu: hub (knuckle) vertical accelerometer
      travel: false          # suspension/travel: ride-height sensor (sensor_msgs/JointState)
      rate: 200.0            # Hz, also the observer's rate (must divide model.integration_rate)
      seed: 1
      accel_density: 0.0024516625   # m/s^2/sqrt(Hz): 250 ug/sqrt(Hz)
      accel_bias: 0.7354987500      # m/s^2: 75 mg turn-on bias (one standard deviation)
      accel_bias_walk: 0.0003       # m/s^2/sqrt(s): bias instability
      travel_noise: 0.0001          # m per sample
    observer:                # ride_observer_node (model/observer.py)
      sensors: body          # body | body+hub | body+travel
      lag: 0.025             # s: fixed lag of the estimate (0: the filter itself)
      speed_source: road     # road (road/profile, the simulated suite) | odom (nav_msgs/Odometry)
    # the road publisher's drive (only road_profile_publisher reads these; kept in /** so that a plain
    # `-p publish_clock:=true` or a launch file's parameters override them)
    publish_period: 0.005    # s: road/profile blocks (the demo and the launch file use 0.05 under the clock)
    publish_clock: false     # true: drive /clock (simulated time, in lockstep with the other nodes)
    clock_rate: 1.0          # with publish_clock: most simulated s per wall s (0: as fast as they allow)
    wait_for_subscribers: 0
    end_time: 0.0            # with publish_clock: stop the drive after this simulated time (0: never)
    lockstep:
      consumers: 0           # with publish_clock: consumers to wait for before the clock starts
      lead: 0.2              # s: simulated time runs at most this far ahead of the slowest consumer
      timeout: 20.0          # s: a consumer stalled this long (wall time) is left behind
road_profile_publisher:
  ros__parameters:
    frame_id: road
hybrid_model_node:
  ros__parameters:
    frame_id: base_link
    contact_frame_id: tire_contact
