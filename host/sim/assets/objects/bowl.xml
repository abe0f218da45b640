<!-- A round bowl: a base disc and twelve wall segments of inner radius ~6.5 cm. $X $Y: centre. -->
<body name="bowl" pos="$X $Y 0">
  <geom name="bowl_base" type="cylinder" pos="0 0 0.004" size="0.08 0.004" rgba="0.92 0.92 0.95 1"/>
  <replicate count="12" euler="0 0 0.5235988">
    <geom type="box" pos="0.074 0 0.022" size="0.006 0.021 0.022" rgba="0.92 0.92 0.95 1"/>
  </replicate>
</body>
