<!-- A puck to push and the target disc to push it onto. $X $Y: puck; $GX $GY: target. -->
<body name="puck" pos="$X $Y 0.015">
  <freejoint name="puck"/>
  <geom name="puck" type="cylinder" size="0.03 0.015" rgba="0.15 0.35 0.85 1" mass="0.1" friction="0.6 0.005 0.0001"/>
</body>
<geom name="goal" type="cylinder" pos="$GX $GY 0.0008" size="0.035 0.0008" rgba="0.2 0.75 0.3 1" contype="0" conaffinity="0"/>
