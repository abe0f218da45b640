<!-- A 4 cm cube. $NAME: body name; $X $Y: centre; $R $G $B: colour. -->
<body name="$NAME" pos="$X $Y 0.02">
  <freejoint name="$NAME"/>
  <geom name="$NAME" type="box" size="0.02 0.02 0.02" rgba="$R $G $B 1" mass="0.05" condim="4" friction="1.2 0.01 0.001"/>
</body>
