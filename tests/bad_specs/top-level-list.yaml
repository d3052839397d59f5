# bad spec: a list instead of a mapping
# expect-field: <top>
- name
- sample_time
