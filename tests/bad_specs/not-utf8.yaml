# bad spec: Latin-1 bytes
# expect-field: <file>
name: café
