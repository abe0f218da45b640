<!-- A chest with one drawer that slides out towards the robot (-y); a horizontal bar handle
     on its front. Slide 0 is closed, positive is out. $X $Y: chest centre. -->
<body name="chest" pos="$X $Y 0">
  <geom type="box" pos="0 0.1 0.075" size="0.12 0.01 0.075" rgba="0.35 0.5 0.7 1"/>
  <geom type="box" pos="-0.11 0 0.075" size="0.01 0.1 0.075" rgba="0.35 0.5 0.7 1"/>
  <geom type="box" pos="0.11 0 0.075" size="0.01 0.1 0.075" rgba="0.35 0.5 0.7 1"/>
  <geom type="box" pos="0 0 0.145" size="0.12 0.11 0.005" rgba="0.35 0.5 0.7 1"/>
  <body name="drawer" pos="0 0 0">
    <joint name="drawer" type="slide" axis="0 -1 0" range="0 0.15" damping="4" frictionloss="0.05"/>
    <geom class="moving" name="drawer_front" type="box" pos="0 -0.1 0.07" size="0.1 0.006 0.065" rgba="0.55 0.72 0.9 1" mass="0.3"/>
    <geom class="moving" type="box" pos="0 0 0.012" size="0.095 0.095 0.004" rgba="0.55 0.72 0.9 1" mass="0.1"/>
    <geom class="moving" type="box" pos="0 0.09 0.05" size="0.095 0.004 0.04" rgba="0.55 0.72 0.9 1" mass="0.05"/>
    <geom class="moving" name="drawer_handle" type="capsule" fromto="-0.05 -0.16 0.08 0.05 -0.16 0.08" size="0.008" rgba="0.2 0.2 0.22 1"/>
    <geom class="moving" type="capsule" fromto="-0.05 -0.106 0.08 -0.05 -0.16 0.08" size="0.006" rgba="0.2 0.2 0.22 1"/>
    <geom class="moving" type="capsule" fromto="0.05 -0.106 0.08 0.05 -0.16 0.08" size="0.006" rgba="0.2 0.2 0.22 1"/>
  </body>
</body>
