name: robustness_15_pa10_raster
robot:
  urdf: @ROBOTS@/pa10.urdf
  base:
    xyz:
    - 0
    - 0
    - 0.0
    rpy_deg:
    - 0
    - 0
    - 0
  flange: flange
  home_deg:
  - -44.5071
  - -55.8302
  - -1.3763
  - -57.9103
  - -56.3349
  - -66.1681
  - 127.9707
  velocity_limits_deg_s:
  - 57.3
  - 57.3
  - 114.6
  - 114.6
  - 360
  - 360
  - 360
  acceleration_limits_deg_s2:
  - 115
  - 115
  - 229
  - 229
  - 720
  - 720
  - 720
  jerk_limits_deg_s3:
  - 1150
  - 1150
  - 2290
  - 2290
  - 7200
  - 7200
  - 7200
robot_holds: tool
workpiece:
  mesh: last.stl
  mesh_units: mm
  pose:
    xyz:
    - 473.2
    - 426.5
    - 300.0
    rpy_deg:
    - 0.0
    - 0.0
    - -17.318
tools:
  brush:
    type: torus
    R_mm: 50
    r_mm: 25
    joints_deg:
      phi:
      - -60
      - 60
      gamma:
      - -50
      - 50
    mount:
      xyz:
      - 0
      - 0
      - 100
      rpy_deg:
      - 0
      - 30
      - 0
    virtual_inertia: 0.5
obstacles:
- name: fixture_post
  box_mm:
  - 50
  - 50
  - 78.702
  pose:
    xyz:
    - 543.953
    - 405.714
    - 79.351
    rpy_deg:
    - 0
    - 0
    - 0
- name: fixture_plate
  box_mm:
  - 300
  - 300
  - 40
  pose:
    xyz:
    - 543.953
    - 405.714
    - 20.0
    rpy_deg:
    - 0
    - 0
    - 0
- name: floor
  box_mm:
  - 4000
  - 4000
  - 20
  pose:
    xyz:
    - 0
    - 0
    - -20
    rpy_deg:
    - 0
    - 0
    - 0
process:
  tool: brush
  feed_speed_mm_s: 40
output:
  rate_hz: 250
  formats:
  - csv
