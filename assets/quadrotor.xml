<!--
  MAUP quadrotor: an X-configuration quadrotor whose mass, rotor disc area and hover rotor
  speed are those implied by Table I of the MAUP paper (W = 20 N, A = 0.503 m^2,
  U_tip = 120 m/s). Every number is derived in assets/README.md. SI units throughout.

  Rotor numbering (body frame, x forward, y left, z up), yaw sign s_i:
    0 front-left  (+x, +y)  s = +1
    1 back-left   (-x, +y)  s = -1
    2 back-right  (-x, -y)  s = +1
    3 front-right (+x, -y)  s = -1
  Motor i produces thrust T_i = act_i along the rotor axis (site z) and the body yaw torque
  s_i k_m T_i through its gear "0 0 1 0 0 s_i*k_m". ctrl is the commanded thrust in N; act
  follows it with a first-order lag of time constant 0.04 s (dyntype="filterexact": the
  exact discrete solution of the lag, so act(t) = ctrl (1 - exp(-t / 0.04 s)) for a step).
-->
<mujoco model="maup_quadrotor">
  <compiler angle="radian" autolimits="true"/>

  <!-- 500 Hz physics. Fluid drag is off (density = viscosity = 0): fuselage drag is applied
       explicitly by the simulation, so it is not counted twice. -->
  <option timestep="0.002" gravity="0 0 -9.80665" density="0" viscosity="0"/>

  <default>
    <default class="quadrotor">
      <geom mass="0" contype="0" conaffinity="0"/>
      <site group="5"/>
      <general dyntype="filterexact" dynprm="0.04" gaintype="fixed" gainprm="1" biastype="none"
        ctrlrange="0 12.5"/>
      <default class="visual">
        <geom group="2"/>
        <default class="rotor">
          <!-- The rotor disc: size[0] is the rotor radius R that the power model reads. -->
          <geom type="cylinder" size="0.2001 0.004" material="rotor_disc"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" type="box"/>
      </default>
      <default class="thrust">
        <site type="cylinder" size="0.01 0.01"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="body_grey" rgba="0.25 0.27 0.30 1"/>
    <material name="arm_black" rgba="0.08 0.08 0.09 1"/>
    <material name="front_red" rgba="0.85 0.15 0.12 1"/>
    <material name="rotor_disc" rgba="0.65 0.70 0.75 0.35"/>
  </asset>

  <worldbody>
    <body name="quadrotor" pos="0 0 0.1" childclass="quadrotor">
      <freejoint name="root"/>
      <!-- Rigid-body properties set explicitly (geom masses are zero). -->
      <inertial pos="0 0 0" mass="2.039432426" diaginertia="0.0325 0.0325 0.0635"/>

      <geom name="fuselage" class="visual" type="box" size="0.09 0.06 0.035"
        material="body_grey"/>
      <geom name="nose" class="visual" type="box" size="0.02 0.03 0.02" pos="0.10 0 0"
        material="front_red"/>
      <geom name="arm_0" class="visual" type="capsule" size="0.012"
        fromto="0 0 0 0.22627417 0.22627417 0.03" material="arm_black"/>
      <geom name="arm_1" class="visual" type="capsule" size="0.012"
        fromto="0 0 0 -0.22627417 0.22627417 0.03" material="arm_black"/>
      <geom name="arm_2" class="visual" type="capsule" size="0.012"
        fromto="0 0 0 -0.22627417 -0.22627417 0.03" material="arm_black"/>
      <geom name="arm_3" class="visual" type="capsule" size="0.012"
        fromto="0 0 0 0.22627417 -0.22627417 0.03" material="arm_black"/>
      <geom name="rotor_0" class="rotor" pos="0.22627417 0.22627417 0.04"/>
      <geom name="rotor_1" class="rotor" pos="-0.22627417 0.22627417 0.04"/>
      <geom name="rotor_2" class="rotor" pos="-0.22627417 -0.22627417 0.04"/>
      <geom name="rotor_3" class="rotor" pos="0.22627417 -0.22627417 0.04"/>
      <geom name="hull" class="collision" size="0.10 0.07 0.04"/>

      <!-- Thrust sites: hub centres, z axis = rotor axis (aligned with the body z axis). -->
      <site name="thrust_0" class="thrust" pos="0.22627417 0.22627417 0.04"/>
      <site name="thrust_1" class="thrust" pos="-0.22627417 0.22627417 0.04"/>
      <site name="thrust_2" class="thrust" pos="-0.22627417 -0.22627417 0.04"/>
      <site name="thrust_3" class="thrust" pos="0.22627417 -0.22627417 0.04"/>
      <site name="imu" pos="0 0 0"/>

      <!-- Downward-looking camera: looks along -z of the body, image up = body +x. -->
      <camera name="down" pos="0 0 -0.04" xyaxes="0 -1 0 1 0 0" fovy="40"/>
      <!-- Gimbal-stabilised nadir camera (mode="track"): follows the body's position but keeps
           its world orientation, straight down with image up = world +x, however the UAV
           tilts. The default camera for rendering and footprints. -->
      <camera name="nadir" mode="track" pos="0 0 -0.04" xyaxes="0 -1 0 1 0 0" fovy="40"/>
    </body>
  </worldbody>

  <actuator>
    <general name="motor_0" class="quadrotor" site="thrust_0" gear="0 0 1 0 0 0.0206"/>
    <general name="motor_1" class="quadrotor" site="thrust_1" gear="0 0 1 0 0 -0.0206"/>
    <general name="motor_2" class="quadrotor" site="thrust_2" gear="0 0 1 0 0 0.0206"/>
    <general name="motor_3" class="quadrotor" site="thrust_3" gear="0 0 1 0 0 -0.0206"/>
  </actuator>

  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accelerometer" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <velocimeter name="rotor_vel_0" site="thrust_0"/>
    <velocimeter name="rotor_vel_1" site="thrust_1"/>
    <velocimeter name="rotor_vel_2" site="thrust_2"/>
    <velocimeter name="rotor_vel_3" site="thrust_3"/>
    <actuatorfrc name="motor_thrust_0" actuator="motor_0"/>
    <actuatorfrc name="motor_thrust_1" actuator="motor_1"/>
    <actuatorfrc name="motor_thrust_2" actuator="motor_2"/>
    <actuatorfrc name="motor_thrust_3" actuator="motor_3"/>
  </sensor>

  <!-- Hover at 50 m: each motor commands (and has reached) m g / 4 = 5 N. -->
  <keyframe>
    <key name="hover" qpos="0 0 50 1 0 0 0" act="5 5 5 5" ctrl="5 5 5 5"/>
  </keyframe>
</mujoco>
