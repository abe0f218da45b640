<!-- A cabinet (open towards the robot, -y) with a door hinged on its left edge and a
     horizontal bar handle near the free edge. The door opens towards the robot: hinge angle
     0 is closed, negative opens. $X $Y: cabinet centre. -->
<body name="cabinet" pos="$X $Y 0">
  <geom type="box" pos="0 0.08 0.11" size="0.11 0.01 0.11" rgba="0.55 0.38 0.6 1"/>
  <geom type="box" pos="-0.1 0 0.11" size="0.01 0.08 0.11" rgba="0.55 0.38 0.6 1"/>
  <geom type="box" pos="0.1 0 0.11" size="0.01 0.08 0.11" rgba="0.55 0.38 0.6 1"/>
  <geom type="box" pos="0 0 0.215" size="0.11 0.09 0.005" rgba="0.55 0.38 0.6 1"/>
  <body name="door" pos="-0.105 -0.09 0">
    <joint name="door" type="hinge" axis="0 0 1" range="-1.7 0" damping="0.6" frictionloss="0.02" ref="0"/>
    <geom class="moving" name="door" type="box" pos="0.105 0 0.11" size="0.104 0.005 0.105" rgba="0.75 0.6 0.85 1" mass="0.3"/>
    <geom class="moving" name="door_handle" type="capsule" fromto="0.12 -0.075 0.13 0.19 -0.075 0.13" size="0.008" rgba="0.2 0.2 0.22 1"/>
    <geom class="moving" type="capsule" fromto="0.12 -0.005 0.13 0.12 -0.075 0.13" size="0.006" rgba="0.2 0.2 0.22 1"/>
    <geom class="moving" type="capsule" fromto="0.19 -0.005 0.13 0.19 -0.075 0.13" size="0.006" rgba="0.2 0.2 0.22 1"/>
  </body>
</body>
