<!-- A two-link planar arm with built-in motors: the testbed's third arm, written to show
     that a new arm needs only its own plant package, model folder and scenario
     (tests/test_third_arm.py). Numbers are round illustrative values, not a real robot:
     links 0.5 m and 0.4 m of 4 kg and 2 kg, direct-drive motors of 60 N m peak. -->
<mujoco model="twolink">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="twolink">
      <joint type="hinge" axis="0 -1 0" damping="0.5" armature="0.01" range="-2.6 2.6"/>
      <motor ctrlrange="-60 60" gear="1"/>
      <geom type="capsule" size="0.04" contype="0" conaffinity="0" rgba="0.7 0.7 0.75 1"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.5" childclass="twolink">
      <geom type="cylinder" size="0.08 0.05" mass="10"/>
      <body name="upper_link">
        <joint name="shoulder"/>
        <geom fromto="0 0 0 0.5 0 0" mass="4"/>
        <body name="fore_link" pos="0.5 0 0">
          <joint name="elbow"/>
          <geom fromto="0 0 0 0.4 0 0" mass="2"/>
          <site name="tool" pos="0.4 0 0" size="0.01"/>
        </body>
      </body>
    </body>
    <!-- the payload: welded to the flange (fore_link) by payload_weld; the gravcomp lets
         the engine park a rigidly held payload weightless -->
    <body name="payload" pos="1.0 0 0.5" gravcomp="1e-9">
      <freejoint name="payload_free"/>
      <geom name="payload_box" type="box" size="0.05 0.05 0.05" mass="1" contype="1"
            conaffinity="1" rgba="0.3 0.6 0.9 1"/>
    </body>
  </worldbody>

  <equality>
    <weld name="payload_weld" body1="fore_link" body2="payload" relpose="0.5 0 0 1 0 0 0"
          solref="0.002 1"/>
  </equality>

  <contact>
    <exclude body1="fore_link" body2="payload"/>
  </contact>

  <actuator>
    <motor name="shoulder" joint="shoulder" class="twolink"/>
    <motor name="elbow" joint="elbow" class="twolink"/>
  </actuator>

  <keyframe>
    <key name="home"/>
  </keyframe>
</mujoco>
