# bad spec: an empty file (comments only)
# expect-field: <file>
