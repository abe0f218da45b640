<!-- A rectangular tray, 16 x 12 cm inside. $X $Y: centre. -->
<body name="tray" pos="$X $Y 0">
  <geom name="tray_base" type="box" pos="0 0 0.004" size="0.09 0.07 0.004" rgba="0.25 0.6 0.45 1"/>
  <geom type="box" pos="0.085 0 0.02" size="0.005 0.07 0.02" rgba="0.25 0.6 0.45 1"/>
  <geom type="box" pos="-0.085 0 0.02" size="0.005 0.07 0.02" rgba="0.25 0.6 0.45 1"/>
  <geom type="box" pos="0 0.065 0.02" size="0.09 0.005 0.02" rgba="0.25 0.6 0.45 1"/>
  <geom type="box" pos="0 -0.065 0.02" size="0.09 0.005 0.02" rgba="0.25 0.6 0.45 1"/>
</body>
