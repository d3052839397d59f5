# bad spec: a tab where YAML wants spaces
# expect-field: <yaml>
name: x
robot:
	velocity_damping: 0.05
