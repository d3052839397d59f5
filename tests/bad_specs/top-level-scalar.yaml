# bad spec: a bare string
# expect-field: <top>
just some text
