<!-- A push button on the front (robot-facing, -y) face of an upright box, pressed along +y.
     $X $Y: box centre on the table. -->
<body name="button_box" pos="$X $Y 0">
  <geom name="button_box" type="box" pos="0 0 0.08" size="0.05 0.03 0.08" rgba="0.9 0.78 0.2 1"/>
  <body name="button" pos="0 -0.03 0.1" gravcomp="1">
    <joint name="button" type="slide" axis="0 1 0" range="0 0.02" stiffness="150" springref="0" damping="3"/>
    <geom name="button" class="moving" type="cylinder" zaxis="0 1 0" pos="0 -0.012 0" size="0.022 0.012" rgba="0.85 0.1 0.1 1" mass="0.02"/>
  </body>
</body>
