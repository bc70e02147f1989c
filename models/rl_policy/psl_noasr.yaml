net:
  input: 75
  width: 8
view: PSL
