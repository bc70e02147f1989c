arch: small
input: 75
msf: true
width: 16
grid: 4
