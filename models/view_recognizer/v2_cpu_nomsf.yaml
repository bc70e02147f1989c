arch: small
input: 75
msf: false
width: 16
grid: 4
