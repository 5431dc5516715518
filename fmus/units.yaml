# SI units used by the units' variables: name -> FMI 2.0 BaseUnit exponents.
# A connection between two variables is only valid when their unit names agree.
"1": {}
m: {m: 1}
m/s: {m: 1, s: -1}
m/s2: {m: 1, s: -2}
rad: {rad: 1}
rad/s: {rad: 1, s: -1}
s: {s: 1}
1/s: {s: -1}
Hz: {s: -1}
kg: {kg: 1}
N: {kg: 1, m: 1, s: -2}
N/m: {kg: 1, s: -2}
N.s/m: {kg: 1, s: -1}
J: {kg: 1, m: 2, s: -2}
W: {kg: 1, m: 2, s: -3}
rad/(m.s): {rad: 1, m: -1, s: -1}
px: {}
J/rad: {kg: 1, m: 2, s: -2, rad: -1}
J/rad2: {kg: 1, m: 2, s: -2, rad: -2}
