net:
  input: 75
  width: 8
  heading: true
view: PSAP
