<!--
  The paper's quadrotor (Saif et al., Table 1) in MJCF: one rigid body with a free joint,
  four rotor sites in the "+" layout implied by Eq. (3), and one thrust motor per rotor.

  Units: SI. Frame: body x forward (rotor 1), z up.
  * Mass and inertia are explicit (Table 1); visual geoms carry no mass
    (compiler inertiafromgeom="false").
  * Rotor i sits at arm length l = 0.225 m: 1 on +x, 2 on -y, 3 on -x, 4 on +y.
  * Each motor's control is its rotor thrust f_i = b w_i^2 (N) along body z at the rotor
    site; its gear's last entry is the yaw reaction torque per newton, +-d/b =
    +-1.12e-6 / 2.923e-5 = +-0.0383168 m. Rotors 1 and 3 (opposite each other) turn the same
    way and push the body +z; rotors 2 and 4 push it -z.
  * ctrlrange is [0, b w_max^2] with w_max = 405 rad/s (assumed; ~2x hover).
  The scene builder (quadformation/scene.py) reads this file and applies a scenario's
  parameters: magnitudes from the parameter set, directions and spin signs from here.
-->
<mujoco model="quadrotor">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="quadrotor" pos="0 0 0">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.486" diaginertia="4.856e-3 4.856e-3 8.801e-3"/>
      <geom name="hull" type="box" size="0.06 0.06 0.025" rgba="0.8 0.2 0.2 1"
            contype="1" conaffinity="1"/>
      <geom name="arm_x" type="capsule" fromto="-0.225 0 0 0.225 0 0" size="0.012"
            rgba="0.25 0.25 0.25 1" contype="0" conaffinity="0"/>
      <geom name="arm_y" type="capsule" fromto="0 -0.225 0 0 0.225 0" size="0.012"
            rgba="0.25 0.25 0.25 1" contype="0" conaffinity="0"/>
      <geom name="prop1" type="cylinder" pos="0.225 0 0.02" size="0.1 0.004"
            rgba="0.8 0.2 0.2 0.45" contype="0" conaffinity="0"/>
      <geom name="prop2" type="cylinder" pos="0 -0.225 0.02" size="0.1 0.004"
            rgba="0.15 0.15 0.15 0.45" contype="0" conaffinity="0"/>
      <geom name="prop3" type="cylinder" pos="-0.225 0 0.02" size="0.1 0.004"
            rgba="0.15 0.15 0.15 0.45" contype="0" conaffinity="0"/>
      <geom name="prop4" type="cylinder" pos="0 0.225 0.02" size="0.1 0.004"
            rgba="0.15 0.15 0.15 0.45" contype="0" conaffinity="0"/>
      <site name="rotor1" pos="0.225 0 0" size="0.01"/>
      <site name="rotor2" pos="0 -0.225 0" size="0.01"/>
      <site name="rotor3" pos="-0.225 0 0" size="0.01"/>
      <site name="rotor4" pos="0 0.225 0" size="0.01"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="rotor1" site="rotor1" gear="0 0 1 0 0 0.0383168" ctrlrange="0 4.7944"/>
    <motor name="rotor2" site="rotor2" gear="0 0 1 0 0 -0.0383168" ctrlrange="0 4.7944"/>
    <motor name="rotor3" site="rotor3" gear="0 0 1 0 0 0.0383168" ctrlrange="0 4.7944"/>
    <motor name="rotor4" site="rotor4" gear="0 0 1 0 0 -0.0383168" ctrlrange="0 4.7944"/>
  </actuator>
</mujoco>
