# bad spec: unclosed flow sequence
# expect-field: <yaml>
name: [unclosed
sample_time: 0.001
