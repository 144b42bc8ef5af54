<mujoco model="twolink scene">
  <include file="twolink.xml"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="3 3 0.05" contype="1" conaffinity="1"/>
  </worldbody>
</mujoco>
