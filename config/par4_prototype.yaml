# Par4, first prototype (thesis §2.2.5): L = 0.35 m, l = 0.80 m, workspace 0.95 m x 0.35 m.
# Units: SI (m, rad, s, kg, N m); keys ending in _deg are degrees. Loaded by
# par4_driver.model.config.load_robot_config; unknown keys are errors. Original plate.
name: par4_prototype
geometry:
  arm_length: 0.35             # L [m]
  forearm_length: 0.80         # l [m], equivalent forearm bar
  base_radius: 0.275           # R [m], motors on this circle ...
  motor_angles_deg: [45, 135, 225, 315]   # ... at these polar angles (chain i <-> joint_i)
  forearm_spacing: 0.06        # s [m], distance between the two ball joints of a forearm
  plate:
    variant: original          # symmetric (tool in the middle, §3.4) | original (tool on half-plate A)
    a: 0.05                    # [m] forearm attachment offset along x on the half-plates
    b: 0.0                     # [m] forearm attachment offset along y
    h: 0.10                    # [m] radius of the Π joint between the half-plates
amplifier:
  ratio: 5                     # pulley ratio r
  contact: external            # external (α = 1): ρ = r - 1 = 4, tool yaw = -4 θ; internal: ρ = r + 1, +ρθ
joint_limits:
  position_min_deg: -100.0     # the nominal workspace needs q in [-90, 97] deg (checked on load)
  position_max_deg: 110.0
  velocity_max: 54.9           # [rad/s] = 11000 rpm / gear 21
  acceleration_max: 3000.0     # [rad/s^2]
workspace:                     # nominal: cylinder of diameter 0.95 m, 0.35 m high
  diameter: 0.95
  z_min: -0.80
  z_max: -0.45
  theta_min_deg: -45.0         # plate angle θ; tool yaw = -4 θ gives ±180 deg
  theta_max_deg: 45.0
drives:                        # at the arm, after the planetary gear 21 (§2.2.5)
  torque_nominal: 71.4         # [N m] 3.4 N m x 21
  torque_peak: 214.2           # [N m] not in the thesis: 3x nominal, a common servo rating
  speed_max: 54.9              # [rad/s]
dynamics:                      # Table 3.1, identified on the prototype, per chain, output side
  i_act: 0.113                 # [kg m^2] arm + forearm + motor/gear inertia
  m1: 0.8043                   # m'_1 [kg] half-plate A (+ plate bars + forearm halves)
  m2: 0.8594                   # m'_2 [kg] half-plate B
  gravity_moment: 1.33         # g (L_G m4 + L m5) [N m]
  f_s: 2.43                    # dry friction [N m]
  # Table 3.1 prints f_v = 20.4 N m s/rad: at 20 rad/s that asks 408 N m, six times what the
  # drives deliver on a robot that reached 16 g. Probably a 10^3 slip: we use 0.0204.
  f_v: 0.0204                  # viscous friction [N m s/rad]
  g: 9.81                      # [m/s^2]
payload:
  mass: 0.1                    # [kg] at the tool point
  inertia: 1.0e-4              # [kg m^2] about the tool axis
