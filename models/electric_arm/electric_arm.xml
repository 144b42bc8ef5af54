<mujoco model="electric_arm">
  <!-- Electric d-c motor arm ("IRb-60 class" of the paper's section 2; PUMA 560 joints 1-3 as
       the documented proxy): waist, shoulder, elbow, each a permanent-magnet d-c motor
       through a gear train, current (torque) driven. Every number: README.md. -->
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="electric_arm">
      <joint type="hinge"/>
      <!-- current-mode drive: ctrl is the commanded motor torque (N m), the amplifier
           compensates back-EMF up to its 40 V rail (controller Vmax); motor data: README -->
      <dcmotor motorconst="0.228" resistance="2.1" input="ff" controller="0 0 0 0 0 40"
        armature="200e-6" ctrlrange="-0.9 0.9" ctrllimited="true"/>
      <site group="4" size="0.01"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" material="grey"/>
      </default>
      <default class="collision">
        <geom contype="1" conaffinity="0" group="3" density="0"/>
        <default class="collision_above_floor">
          <geom contype="2"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="grey" rgba="0.8 0.8 0.82 1"/>
    <material name="dark" rgba="0.15 0.15 0.17 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="electric_arm">
      <geom name="pedestal_visual" class="visual" type="cylinder" size="0.1 0.27" pos="0 0 0.27" material="dark"/>
      <geom name="pedestal_collision" class="collision_above_floor" type="cylinder" size="0.1 0.27" pos="0 0 0.27"/>
      <body name="turret" pos="0 0 0.54">
        <!-- link 1: only its inertia about the waist axis is given (m = 0) -->
        <inertial pos="0 0 0" mass="1e-3" diaginertia="0.35 0.35 0.35"/>
        <joint name="waist" axis="0 0 1" range="-2.79 2.79" frictionloss="25.98"/>
        <geom name="turret_visual" class="visual" type="cylinder" size="0.09 0.07" pos="0 0 0.06"/>
        <geom name="turret_collision" class="collision_above_floor" type="cylinder" size="0.09 0.07" pos="0 0 0.06"/>
        <body name="upper_arm" pos="0 0 0.13">
          <!-- link 2: 17.4 kg, centre of mass 0.068 m along the arm and 0.2275 m along the
               shoulder axis (the PUMA's shoulder offset), principal inertias at the centre -->
          <inertial pos="0.068 0.2275 0.006" mass="17.4" diaginertia="0.13 0.539 0.524"/>
          <joint name="shoulder" axis="0 -1 0" range="-0.8 2.0" frictionloss="10.62"/>
          <geom name="upper_arm_visual" class="visual" type="capsule" size="0.06" fromto="0 0 0 0.4318 0 0"/>
          <geom name="upper_arm_collision" class="collision_above_floor" type="capsule" size="0.06" fromto="0 0 0 0.4318 0 0"/>
          <body name="forearm" pos="0.4318 0 0">
            <!-- link 3: 4.8 kg, centre of mass 0.070 m along the forearm (on its line: the PUMA's
                 -0.0203 m offset cancels the dropped a3), inertias of RTB puma560 -->
            <inertial pos="0.070 0.0141 0" mass="4.8" diaginertia="0.020 0.086 0.066"/>
            <joint name="elbow" axis="0 -1 0" range="-2.5 0.7" frictionloss="6.36"/>
            <geom name="forearm_visual" class="visual" type="capsule" size="0.04" fromto="0 0 0 0.4318 0 0"/>
            <geom name="forearm_collision" class="collision" type="capsule" size="0.04" fromto="0 0 0 0.4318 0 0"/>
            <!-- links 4-6 (the wrist, 0.82 + 0.34 + 0.09 kg) lumped at the wrist centre, a
                 body without joints: rigidly part of the forearm -->
            <body name="wrist" pos="0.4318 0 0">
              <inertial pos="0 0 0" mass="1.25" diaginertia="2.25e-3 2.25e-3 2.25e-3"/>
              <geom name="wrist_visual" class="visual" type="sphere" size="0.045" material="dark"/>
            </body>
            <site name="tool" pos="0.4883 0 0" zaxis="1 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- gear ratios and motor-side viscous friction B (N m s/rad) of PUMA joints 1-3 -->
    <dcmotor name="waist" class="electric_arm" joint="waist" gear="62.6111" damping="1.48e-3"/>
    <dcmotor name="shoulder" class="electric_arm" joint="shoulder" gear="107.815" damping="0.817e-3"/>
    <dcmotor name="elbow" class="electric_arm" joint="elbow" gear="53.7063" damping="1.38e-3"/>
  </actuator>

</mujoco>
