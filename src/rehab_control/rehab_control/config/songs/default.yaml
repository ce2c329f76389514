# Lantern Walk - an original exercise tune for the FINGER game (rehab-ros).
# 104 notes over 160 s at 104 beats/min: 13 phrases of 8 notes, 20 beats each,
# the first note at beat 8. Targets are finger flexion in m (range 0..0.114 m,
# SPEC 1.3) on four levels 0.035 / 0.055 / 0.075 / 0.095 m; holds are 0, 1 or 2
# beats. Format: see rehab_control.core.notes.
title: Lantern Walk
tempo: 104
duration: 160.0
finger_range: [0.0, 0.114]
notes:
  # phrase 1: verse
  - {time: 4.615, lane: index, target: 0.075, hold: 0.577}  # beat 8
  - {time: 5.769, lane: middle, target: 0.055, hold: 0.000}  # beat 10
  - {time: 6.923, lane: index, target: 0.095, hold: 0.577}  # beat 12
  - {time: 8.077, lane: middle, target: 0.075, hold: 0.000}  # beat 14
  - {time: 9.231, lane: both, target: 0.055, hold: 1.154}  # beat 16
  - {time: 11.538, lane: index, target: 0.075, hold: 0.000}  # beat 20
  - {time: 12.692, lane: middle, target: 0.095, hold: 0.000}  # beat 22
  - {time: 13.846, lane: both, target: 0.075, hold: 1.154}  # beat 24
  # phrase 2: verse
  - {time: 16.154, lane: middle, target: 0.055, hold: 0.000}  # beat 28
  - {time: 17.308, lane: index, target: 0.075, hold: 0.577}  # beat 30
  - {time: 18.462, lane: middle, target: 0.095, hold: 0.000}  # beat 32
  - {time: 19.615, lane: index, target: 0.055, hold: 0.000}  # beat 34
  - {time: 20.769, lane: both, target: 0.075, hold: 0.577}  # beat 36
  - {time: 22.500, lane: middle, target: 0.075, hold: 0.000}  # beat 39
  - {time: 23.654, lane: index, target: 0.095, hold: 0.577}  # beat 41
  - {time: 25.385, lane: both, target: 0.095, hold: 1.154}  # beat 44
  # phrase 3: verse
  - {time: 27.692, lane: index, target: 0.075, hold: 0.577}  # beat 48
  - {time: 28.846, lane: middle, target: 0.055, hold: 0.000}  # beat 50
  - {time: 30.000, lane: index, target: 0.095, hold: 0.577}  # beat 52
  - {time: 31.154, lane: middle, target: 0.075, hold: 0.000}  # beat 54
  - {time: 32.308, lane: both, target: 0.055, hold: 1.154}  # beat 56
  - {time: 34.615, lane: index, target: 0.075, hold: 0.000}  # beat 60
  - {time: 35.769, lane: middle, target: 0.095, hold: 0.000}  # beat 62
  - {time: 36.923, lane: both, target: 0.075, hold: 1.154}  # beat 64
  # phrase 4: chorus
  - {time: 39.231, lane: both, target: 0.095, hold: 0.577}  # beat 68
  - {time: 40.962, lane: index, target: 0.075, hold: 0.000}  # beat 71
  - {time: 42.115, lane: middle, target: 0.075, hold: 0.000}  # beat 73
  - {time: 43.269, lane: index, target: 0.095, hold: 0.577}  # beat 75
  - {time: 45.000, lane: both, target: 0.075, hold: 1.154}  # beat 78
  - {time: 47.308, lane: middle, target: 0.055, hold: 0.000}  # beat 82
  - {time: 48.173, lane: index, target: 0.055, hold: 0.000}  # beat 83.5
  - {time: 49.038, lane: both, target: 0.095, hold: 0.577}  # beat 85
  # phrase 5: bridge
  - {time: 50.769, lane: index, target: 0.035, hold: 0.000}  # beat 88
  - {time: 51.923, lane: index, target: 0.055, hold: 0.000}  # beat 90
  - {time: 53.077, lane: index, target: 0.075, hold: 0.577}  # beat 92
  - {time: 54.808, lane: middle, target: 0.035, hold: 0.000}  # beat 95
  - {time: 55.962, lane: middle, target: 0.055, hold: 0.000}  # beat 97
  - {time: 57.115, lane: middle, target: 0.075, hold: 0.577}  # beat 99
  - {time: 58.846, lane: both, target: 0.055, hold: 0.000}  # beat 102
  - {time: 60.000, lane: both, target: 0.075, hold: 1.154}  # beat 104
  # phrase 6: verse
  - {time: 62.308, lane: middle, target: 0.055, hold: 0.000}  # beat 108
  - {time: 63.462, lane: index, target: 0.075, hold: 0.577}  # beat 110
  - {time: 64.615, lane: middle, target: 0.095, hold: 0.000}  # beat 112
  - {time: 65.769, lane: index, target: 0.055, hold: 0.000}  # beat 114
  - {time: 66.923, lane: both, target: 0.075, hold: 0.577}  # beat 116
  - {time: 68.654, lane: middle, target: 0.075, hold: 0.000}  # beat 119
  - {time: 69.808, lane: index, target: 0.095, hold: 0.577}  # beat 121
  - {time: 71.538, lane: both, target: 0.095, hold: 1.154}  # beat 124
  # phrase 7: chorus
  - {time: 73.846, lane: both, target: 0.095, hold: 0.577}  # beat 128
  - {time: 75.577, lane: index, target: 0.075, hold: 0.000}  # beat 131
  - {time: 76.731, lane: middle, target: 0.075, hold: 0.000}  # beat 133
  - {time: 77.885, lane: index, target: 0.095, hold: 0.577}  # beat 135
  - {time: 79.615, lane: both, target: 0.075, hold: 1.154}  # beat 138
  - {time: 81.923, lane: middle, target: 0.055, hold: 0.000}  # beat 142
  - {time: 82.788, lane: index, target: 0.055, hold: 0.000}  # beat 143.5
  - {time: 83.654, lane: both, target: 0.095, hold: 0.577}  # beat 145
  # phrase 8: chorus
  - {time: 85.385, lane: both, target: 0.095, hold: 0.577}  # beat 148
  - {time: 87.115, lane: index, target: 0.075, hold: 0.000}  # beat 151
  - {time: 88.269, lane: middle, target: 0.075, hold: 0.000}  # beat 153
  - {time: 89.423, lane: index, target: 0.095, hold: 0.577}  # beat 155
  - {time: 91.154, lane: both, target: 0.075, hold: 1.154}  # beat 158
  - {time: 93.462, lane: middle, target: 0.055, hold: 0.000}  # beat 162
  - {time: 94.327, lane: index, target: 0.055, hold: 0.000}  # beat 163.5
  - {time: 95.192, lane: both, target: 0.095, hold: 0.577}  # beat 165
  # phrase 9: verse
  - {time: 96.923, lane: index, target: 0.075, hold: 0.577}  # beat 168
  - {time: 98.077, lane: middle, target: 0.055, hold: 0.000}  # beat 170
  - {time: 99.231, lane: index, target: 0.095, hold: 0.577}  # beat 172
  - {time: 100.385, lane: middle, target: 0.075, hold: 0.000}  # beat 174
  - {time: 101.538, lane: both, target: 0.055, hold: 1.154}  # beat 176
  - {time: 103.846, lane: index, target: 0.075, hold: 0.000}  # beat 180
  - {time: 105.000, lane: middle, target: 0.095, hold: 0.000}  # beat 182
  - {time: 106.154, lane: both, target: 0.075, hold: 1.154}  # beat 184
  # phrase 10: bridge
  - {time: 108.462, lane: index, target: 0.035, hold: 0.000}  # beat 188
  - {time: 109.615, lane: index, target: 0.055, hold: 0.000}  # beat 190
  - {time: 110.769, lane: index, target: 0.075, hold: 0.577}  # beat 192
  - {time: 112.500, lane: middle, target: 0.035, hold: 0.000}  # beat 195
  - {time: 113.654, lane: middle, target: 0.055, hold: 0.000}  # beat 197
  - {time: 114.808, lane: middle, target: 0.075, hold: 0.577}  # beat 199
  - {time: 116.538, lane: both, target: 0.055, hold: 0.000}  # beat 202
  - {time: 117.692, lane: both, target: 0.075, hold: 1.154}  # beat 204
  # phrase 11: verse
  - {time: 120.000, lane: middle, target: 0.055, hold: 0.000}  # beat 208
  - {time: 121.154, lane: index, target: 0.075, hold: 0.577}  # beat 210
  - {time: 122.308, lane: middle, target: 0.095, hold: 0.000}  # beat 212
  - {time: 123.462, lane: index, target: 0.055, hold: 0.000}  # beat 214
  - {time: 124.615, lane: both, target: 0.075, hold: 0.577}  # beat 216
  - {time: 126.346, lane: middle, target: 0.075, hold: 0.000}  # beat 219
  - {time: 127.500, lane: index, target: 0.095, hold: 0.577}  # beat 221
  - {time: 129.231, lane: both, target: 0.095, hold: 1.154}  # beat 224
  # phrase 12: chorus
  - {time: 131.538, lane: both, target: 0.095, hold: 0.577}  # beat 228
  - {time: 133.269, lane: index, target: 0.075, hold: 0.000}  # beat 231
  - {time: 134.423, lane: middle, target: 0.075, hold: 0.000}  # beat 233
  - {time: 135.577, lane: index, target: 0.095, hold: 0.577}  # beat 235
  - {time: 137.308, lane: both, target: 0.075, hold: 1.154}  # beat 238
  - {time: 139.615, lane: middle, target: 0.055, hold: 0.000}  # beat 242
  - {time: 140.481, lane: index, target: 0.055, hold: 0.000}  # beat 243.5
  - {time: 141.346, lane: both, target: 0.095, hold: 0.577}  # beat 245
  # phrase 13: coda
  - {time: 143.077, lane: index, target: 0.075, hold: 0.577}  # beat 248
  - {time: 144.231, lane: middle, target: 0.055, hold: 0.000}  # beat 250
  - {time: 145.385, lane: index, target: 0.095, hold: 0.577}  # beat 252
  - {time: 146.538, lane: middle, target: 0.075, hold: 0.000}  # beat 254
  - {time: 147.692, lane: both, target: 0.055, hold: 1.154}  # beat 256
  - {time: 150.000, lane: index, target: 0.075, hold: 0.000}  # beat 260
  - {time: 151.154, lane: middle, target: 0.095, hold: 0.000}  # beat 262
  - {time: 152.308, lane: both, target: 0.075, hold: 1.154}  # beat 264
