<!-- A faucet: a post with a lever that turns about the vertical. Angle 0 is the start;
     positive turns counter-clockwise seen from above. $X $Y: post; $YAW: the lever's initial
     heading (rad, from +x). -->
<body name="faucet" pos="$X $Y 0">
  <geom type="cylinder" pos="0 0 0.05" size="0.03 0.05" rgba="0.7 0.72 0.75 1"/>
  <geom type="capsule" fromto="0 0 0.05 0 0.07 0.05" size="0.012" rgba="0.7 0.72 0.75 1"/>
  <body name="faucet_lever" pos="0 0 0.11" euler="0 0 $YAW">
    <joint name="faucet" type="hinge" axis="0 0 1" range="-0.5 2.5" damping="0.4" frictionloss="0.02"/>
    <geom class="moving" type="cylinder" pos="0 0 0" size="0.022 0.012" rgba="0.2 0.2 0.22 1" mass="0.05"/>
    <geom class="moving" name="faucet_lever" type="capsule" fromto="0 0 0.004 0.12 0 0.004" size="0.009" rgba="0.85 0.1 0.1 1" mass="0.05"/>
  </body>
</body>
