<!-- A push button on top of a box, pressed downwards. $X $Y: box centre on the table. -->
<body name="button_box" pos="$X $Y 0">
  <geom name="button_box" type="box" pos="0 0 0.03" size="0.045 0.045 0.03" rgba="0.9 0.78 0.2 1"/>
  <body name="button" pos="0 0 0.06" gravcomp="1">
    <joint name="button" type="slide" axis="0 0 1" range="-0.02 0" stiffness="150" springref="0" damping="3"/>
    <geom name="button" class="moving" type="cylinder" pos="0 0 0.012" size="0.022 0.012" rgba="0.85 0.1 0.1 1" mass="0.02"/>
  </body>
</body>
