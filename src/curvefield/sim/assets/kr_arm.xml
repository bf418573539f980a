<!--
  A 6-DOF KUKA KR 5 (arc) class industrial arm for curvefield's manipulator example
  (Sec. VI-E of Rezende, Goncalves, Pimenta, IEEE T-RO 2022, Figs. 11-12).

  Kinematics: standard Denavit-Hartenberg, A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i),
  theta_i = q_i + offset_i. Table of roboticstoolbox-python's models.DH.KR5 (version 1.5.0,
  "updated values from ARTE", ARTE robots/KUKA/KR5_arc/parameters.m):

     i    d_i [m]   a_i [m]   alpha_i    offset_i
     1    0.400     0.180     -90 deg       0
     2    0         0.600       0 deg     -90 deg
     3    0         0.120      90 deg     -90 deg
     4   -0.620     0         -90 deg       0
     5    0         0          90 deg       0
     6   -0.115     0         180 deg       0

  The offsets are ours (roboticstoolbox's KR5 has none: its q equals our q + offset): they
  make q = 0 the arm stretched straight up, the wrist straight (axes 4 and 6 aligned, a
  wrist singularity): the paper's "all joints at 0, arm stretched out in a singular
  configuration". The tool site "tool" is the DH frame 6 (the flange); its z axis is the tool
  axis, pointing out of the flange.

  How the DH table becomes bodies: body i carries joint i about its own z axis and, at
  q_i = 0, is DH frame i-1 rotated by Rz(offset_i). So body i+1 sits in body i at
  pos = (a_i, 0, d_i) with orientation Rx(alpha_i) Rz(offset_{i+1}), written as
  euler = "alpha_i 0 offset_{i+1}" with the intrinsic sequence xyz; the site sits in body 6
  at (a_6, 0, d_6) with Rx(alpha_6). Link i is drawn by capsules along (0,0,0)-(0,0,d_i)-
  (a_i,0,d_i) in body i.

  Dynamics (assumptions; KUKA does not publish link inertias):
  - masses: link 1 (rotating column) 30 kg, link 2 (upper arm) 20 kg, link 3 (elbow housing
    with the wrist motors) 15 kg, link 4 (forearm) 10 kg, link 5 (wrist) 3 kg, link 6
    (flange and a 0.5 kg pen or torch) 1 kg: 79 kg moving, about two thirds of the KR 5 arc's
    127 kg (the rest is the fixed base). Each link is a solid capsule (two for link 1) of
    uniform density; MuJoCo computes the centre of mass and the inertia tensor from these
    shapes (inertiafromgeom).
  - armature: the motor rotor inertia reflected through the gearbox, gear^2 J_rotor with
    J_rotor = 1.2e-4 kg m^2 (axes 1-3) and 3e-5 kg m^2 (axes 4-6).
  - damping: viscous gearbox friction, 5 N m s/rad (axes 1-3) and 1 N m s/rad (axes 4-6).
  - motors: torque motors; ctrl is the motor torque [N m], the joint torque is gear * ctrl.
    Joint torque limits gear * ctrlrange: 600, 600, 360, 120, 120, 60 N m (about twice the
    largest static gravity torque of each axis with the arm stretched horizontally).
  - joints are unlimited (no hard stops): the KR 5's real ranges (roboticstoolbox, in its
    angles) are A1 +-155, A2 -180..65, A3 -15..158, A4 +-350, A5 +-130, A6 +-350 deg; the
    paper's stretched start is outside the real A3 range, and joint 6 turns without end in
    the example (the paper's joint beyond 2 pi).
  - contacts are disabled: the example has no obstacles and the links' capsules overlap at
    the joints. Gravity is on.
-->
<mujoco model="kr_arm">
  <compiler angle="degree" eulerseq="xyz" autolimits="true" inertiafromgeom="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1" damping="5" armature="2.7"/>
    <geom type="capsule" contype="0" conaffinity="0" rgba="1 0.42 0 1"/>
    <site rgba="0 0 1 1"/>
  </default>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" rgba="0.8 0.8 0.8 1"/>
    <geom name="base" type="cylinder" size="0.16 0.05" pos="0 0 0.05" rgba="0.2 0.2 0.2 1"/>

    <body name="link1" pos="0 0 0" euler="0 0 0">
      <joint name="j1"/>
      <geom name="link1_column" fromto="0 0 0.1 0 0 0.4" size="0.12" mass="22"/>
      <geom name="link1_arm" fromto="0 0 0.4 0.18 0 0.4" size="0.1" mass="8"/>

      <body name="link2" pos="0.18 0 0.4" euler="-90 0 -90">
        <joint name="j2"/>
        <geom name="link2" fromto="0 0 0 0.6 0 0" size="0.08" mass="20"/>

        <body name="link3" pos="0.6 0 0" euler="0 0 -90">
          <joint name="j3" armature="1.728"/>
          <geom name="link3" fromto="0 0 0 0.12 0 0" size="0.09" mass="15"/>

          <body name="link4" pos="0.12 0 0" euler="90 0 0">
            <joint name="j4" damping="1" armature="0.192"/>
            <geom name="link4" fromto="0 0 0 0 0 -0.62" size="0.06" mass="10"/>

            <body name="link5" pos="0 0 -0.62" euler="-90 0 0">
              <joint name="j5" damping="1" armature="0.192"/>
              <geom name="link5" type="sphere" size="0.06" mass="3"/>

              <body name="link6" pos="0 0 0" euler="90 0 0">
                <joint name="j6" damping="1" armature="0.075"/>
                <geom name="link6" fromto="0 0 0 0 0 -0.115" size="0.035" mass="1" rgba="0.3 0.3 0.3 1"/>
                <site name="tool" pos="0 0 -0.115" euler="180 0 0" size="0.01"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="m1" joint="j1" gear="150" ctrlrange="-4 4"/>
    <motor name="m2" joint="j2" gear="150" ctrlrange="-4 4"/>
    <motor name="m3" joint="j3" gear="120" ctrlrange="-3 3"/>
    <motor name="m4" joint="j4" gear="80" ctrlrange="-1.5 1.5"/>
    <motor name="m5" joint="j5" gear="80" ctrlrange="-1.5 1.5"/>
    <motor name="m6" joint="j6" gear="50" ctrlrange="-1.2 1.2"/>
  </actuator>
</mujoco>
